"""The passivity layer's telemetry channel, one per side: the observer's energies per axis (master base frame,
translation then rotation), what the controller dissipated, and the peer's energy as the link delivered it (the
link's energy statistics). A core lists the channel among its float channels and packs its values into the record
each cycle (real-time safe: copies into the record)."""

from __future__ import annotations

from operator import add, sub

from teleop.controllers.telemetry_schema import TelemetryChannel, TelemetryField

F8 = "float64"


def passivity_channel(side: str) -> TelemetryChannel:
    gain = (TelemetryField("damping", F8, (6,), "N s/m, N m s/rad", "the damper alpha on the displayed wrench")
            if side == "master" else
            TelemetryField("admittance", F8, (6,), "m/(N s), rad/(N m s)", "the series admittance beta on the motion"))
    fields = (
        TelemetryField("observed_j", F8, (6,), "J", "W = E_in_peer - E_out + E_dissipated: >= 0 is passive"),
        TelemetryField("energy_in_j", F8, (6,), "J", "this port's cumulative input energy (sent to the peer)"),
        TelemetryField("energy_out_j", F8, (6,), "J", "this port's cumulative output energy"),
        TelemetryField("peer_energy_in_j", F8, (6,), "J", "the peer's input energy, the largest the link delivered"),
        TelemetryField("dissipated_j", F8, (6,), "J", "cumulative energy the controller took out"),
        TelemetryField("dissipated_power_w", F8, (), "W", "power the controller took out this cycle"),
        gain,
    )
    if side == "slave":
        fields += (TelemetryField("drift", F8, (6,), "m, rad", "commanded pose minus the clutch's, master base"),)
    return TelemetryChannel(f"/{side}/passivity", f"teleop.{side.capitalize()}Passivity", fields)


def passivity_values(side: str, layer) -> list:
    """The channel's values from the layer (MasterPassivity or SlavePassivity), in field order, as one list of
    floats (the observer's energy W as PortObserver.energy_j computes it, without its array): what a core packs
    into its float block."""
    obs = layer.observer
    out, remote, diss = obs.energy_out_j, obs.remote_in_j, obs.dissipated_j
    # W = remote - out + diss per axis, by map (no comprehension's frame): the same sums in the same order
    return [*map(add, map(sub, remote, out), diss), *obs.energy_in_j, *out, *remote, *diss, layer.dissipated_power_w,
            *(layer.damping if side == "master" else layer.admittance), *(() if side == "master" else layer.offset)]
