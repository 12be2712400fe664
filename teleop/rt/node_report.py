"""What a node reports when it ends: loop timing, the link, the recording, the state changes and faults.

`NodeRun` is filled while the node runs (state changes) and at its end (the loop's, link's, recorder's and
hardware's figures); `as_dict()` is the `--json` object, `text()` the human-readable lines.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from teleop.rt.cycle_phases import phases_text

FAULT = "FAULT"


@dataclass
class NodeRun:
    side: str
    recording_path: str
    state_changes: list[dict] = field(default_factory=list)
    loop: dict = field(default_factory=dict)  # LoopStatistics.as_dict()
    link: dict = field(default_factory=dict)  # LinkStats.summary()
    recording: object = None  # RecorderStats
    hardware: dict = field(default_factory=dict)
    realtime: dict = field(default_factory=dict)
    camera_head: dict | None = None  # NodeCameraHead.summary(): the slave's camera head, when it has one
    trackers: dict = field(default_factory=dict)  # NodeTrackers.summary() (master with trackers, else empty)
    final_state: str | None = None
    stop_requested: bool = False
    ended_ns: int = 0

    def state_change(self, cycle: int, t_ns: int, state: str, event: str) -> None:
        self.state_changes.append({"cycle": cycle, "t_ns": t_ns, "state": state, "event": event})

    @property
    def faults(self) -> list[str]:
        return [c["event"] for c in self.state_changes if c["state"] == FAULT]

    @property
    def exit_code(self) -> int:
        """0: stopped cleanly without a fault; 1: the node went to FAULT during the run (the check failed)."""
        return 1 if self.faults else 0

    def as_dict(self) -> dict:
        loop, link, rec = self.loop, self.link, self.recording
        return {
            "side": self.side,
            "final_state": self.final_state,
            "exit_code": self.exit_code,
            "loop": {"cycles": loop.get("cycles", 0), "lateness_p50_us": loop.get("lateness_p50_us"),
                     "lateness_p99_us": loop.get("lateness_p99_us"), "lateness_max_us": loop.get("lateness_max_us"),
                     "cycle_us_p50": loop.get("execution_p50_us"), "cycle_us_p99": loop.get("execution_p99_us"),
                     "cycle_us_max": loop.get("execution_max_us"), "cycle_us_mean": loop.get("execution_mean_us"),
                     "overruns": loop.get("overruns", 0),
                     "missed_deadlines": loop.get("missed_deadlines", 0),
                     "longest_miss_run": loop.get("longest_miss_run", 0), "resyncs": loop.get("resyncs", 0),
                     "phases": loop.get("phases") or {}},
            "link": {"rtt_p50_us": link.get("rtt_p50_us"), "rtt_p99_us": link.get("rtt_p99_us"),
                     "success_rate": link.get("success_rate"), "success_rate_at_end": link.get("success_rate_at_end"),
                     "lost": link.get("lost"),
                     "accepted": link.get("accepted"), "restarts": link.get("restarts"),
                     "discarded_at_start": link.get("discarded_at_start"),
                     "rejected": sum((link.get("rejected") or {}).values()),
                     "passivity": link.get("passivity")},
            "recording": {"path": self.recording_path, "records": None if rec is None else rec.records,
                          "cycles": None if rec is None else rec.cycles, "dropped": None if rec is None else rec.dropped,
                          "backlog_max": None if rec is None else rec.backlog_max,
                          "loss_reason": "" if rec is None else rec.loss_reason,
                          "black_boxes": [] if rec is None else list(rec.black_boxes)},
            "state_changes": [{k: v for k, v in c.items()} for c in self.state_changes],
            "faults": self.faults,
            "hardware": self.hardware,
            "realtime": self.realtime,
            "trackers": self.trackers,
        } | ({"camera_head": self.camera_head} if self.camera_head is not None else {})

    def text(self) -> str:
        d = self.as_dict()
        loop, link, rec = d["loop"], d["link"], d["recording"]
        num = lambda v, f="{:.0f}": "-" if v is None else f.format(v)  # noqa: E731
        # no state: the core was never configured, the node stopped while its hardware came up
        ended = (f"stopped in {self.final_state}" if self.final_state is not None
                 else "stopped during start-up, before its hardware was active")
        lines = [
            f"teleop {self.side}: {ended}; {loop['cycles']} cycles, lateness p50 "
            f"{num(loop['lateness_p50_us'])} / p99 {num(loop['lateness_p99_us'])} / max "
            f"{num(loop['lateness_max_us'])} us, cycle p50 {num(loop['cycle_us_p50'])} / p99 "
            f"{num(loop['cycle_us_p99'])} us, {loop['overruns']} overruns (longest run {loop['longest_miss_run']})",
            f"  link: rtt p50 {num(link['rtt_p50_us'], '{:.1f}')} / p99 {num(link['rtt_p99_us'], '{:.1f}')} us, "
            f"success rate {num(link['success_rate'], '{:.2f}')}, lost {link['lost']}, rejected {link['rejected']}",
            *passivity_text(link["passivity"]),
            f"  recording: {rec['records']} records of {rec['cycles']} cycles ({rec['dropped']} dropped) in "
            f"{rec['path']}" + (f"; black boxes {', '.join(rec['black_boxes'])}" if rec["black_boxes"] else "")
            + (f"; {rec['loss_reason']}" if rec["loss_reason"] else ""),
            "  states: " + (" -> ".join(c["state"] for c in self.state_changes) or "none"),
        ]
        if loop["phases"]:
            lines.insert(1, phases_text(loop["phases"]))
        head = self.camera_head
        if head is not None:
            lines.append(f"  camera head: head-motion-to-camera latency p50 {num(head['latency_ms_p50'], '{:.1f}')} / "
                         f"p99 {num(head['latency_ms_p99'], '{:.1f}')} ms ({head['latency_samples']} samples), "
                         f"pointing error p50 {num(head['error_deg_p50'], '{:.2f}')} / p99 "
                         f"{num(head['error_deg_p99'], '{:.2f}')} deg, following {head['following_s']:g} s of the "
                         f"last {head['window_s']:g} s")
        if self.trackers:
            from teleop.rt.node_trackers import trackers_text

            lines.append(trackers_text(self.trackers))
        lines += [f"  fault: {f}" for f in self.faults]
        return "\n".join(lines)


def passivity_text(energy: dict | None) -> list[str]:
    """The link's energy line of a node's text report (LinkEnergyStats.summary(), summed over the axes), or none."""
    if not energy or not energy.get("updates"):
        return []
    total = lambda key: sum(energy[key])  # noqa: E731
    return [f"  link energy: in {total('energy_in_j'):.4g} J, out {total('energy_out_j'):.4g} J, the peer's in "
            f"{total('peer_energy_in_j'):.4g} J, dissipated {total('dissipated_j'):.4g} J (peak "
            f"{energy['dissipated_power_max_w']:.3g} W, {energy['acting_cycles']} cycles); observed energy min "
            f"{energy['observed_min_j']:.3g} J (>= 0: passive)"]
