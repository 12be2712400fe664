"""Configuration of the lockstep simulation (config/sim.toml): plants, sensors, link, operator, objects."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

from teleop.controllers.link_loss import LossPolicy
from teleop.drivers.hardware_config import FaultConfig
from teleop.schema import spec
from teleop.sim_hw.environment_cone import ConeParams
from teleop.sim_hw.environment_screw import ScrewParams
from teleop.sim_hw.environment_sponge import SpongeParams
from teleop.sim_hw.jr3_model import Jr3Params
from teleop.sim_hw.operator import ArmImpedance
from teleop.sim_hw.robot_plant import PlantParams


@dataclass(frozen=True, kw_only=True)
class SimLinkParams:
    """The in-memory link between the two sides, and overrides of the graded reaction to its loss (DESIGN.md
    section 7), which is each side's own (its config's [link_loss]): a key left out keeps the side's value."""

    delay_cycles: int = spec(1, ge=1, le=1000, doc="one-way delay of the exchange itself, each direction [control cycles]")
    delay_ms: float = spec(0.0, ge=0, le=1000, doc="the network's one-way latency on top, each direction [ms]")
    jitter_ms: float = spec(0.0, ge=0, le=1000, doc="each packet's extra latency, uniform in [0, jitter_ms] (reorders)")
    loss_probability: float = spec(0.0, ge=0, lt=1, doc="independent loss of each packet")
    damping_after_ms: float | None = spec(
        None, gt=0, doc="both sides' link_loss.damping_after_ms (default: each side's config)")
    hold_ms: float | None = spec(None, gt=0, doc="both sides' link_loss.stop_after_ms (default: each side's config)")
    fade_ms: float | None = spec(None, gt=0, doc="both sides' link_loss.fade_ms (default: each side's config)")
    damping_n_m_s_per_rad: float | None = spec(
        None, ge=0, doc="both sides' link_loss.damping_n_m_s_per_rad (default: each side's config)")

    def policy(self, side: LossPolicy) -> LossPolicy:
        """A side's policy `side` with these overrides (ValueError when they make it inconsistent)."""
        changes = {name: value for name, value in (("damping_after_ms", self.damping_after_ms),
                                                    ("stop_after_ms", self.hold_ms), ("fade_ms", self.fade_ms),
                                                    ("damping_n_m_s_per_rad", self.damping_n_m_s_per_rad))
                   if value is not None}
        try:
            return replace(side, **changes)
        except ValueError as exc:
            raise ValueError(f"link (with the side's link_loss): {exc}") from None


@dataclass(frozen=True, kw_only=True)
class SimPassivityParams:
    """The switch of the two-port passivity layer for the simulation (the rest of its settings: the sides')."""

    enabled: bool = spec(False, doc="the layer on both sides in the simulation, whatever the sides' configs say")


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    substeps: int = spec(10, ge=1, le=100, doc="plant sub-steps per control cycle")
    seed: int = spec(0, ge=0, doc="seed of every random source (noise, loss)")
    velocity_cutoff_hz: float | None = spec(
        None, gt=0, doc="the slave's joint velocity estimate (default: its stiffness_control.velocity_cutoff_hz; "
        "the master's: its joint_control.velocity_cutoff_hz)")
    actuation_delay_cycles: int = spec(
        0, ge=0, le=10, doc="control periods from a reading to the currents answering it acting on the plant, both "
        "sides: a node reads at its cycle's start and writes at its end, and CiA 402 cyclic synchronous targets take "
        "effect at the next SYNC, so on hardware it is 1-2; 0: at once (with hardware = 'io_board' or 'can' the HAL "
        "path has 1 of its own, so 0 and 1 are the same there)")
    hardware: Literal["plant", "io_board", "can"] = spec(
        "plant", doc="how the cores read their hardware: the plants directly (fast), or the whole HAL (RobotHardware "
        "over the I/O board on loopback UDP, or CAN on python-can's virtual bus) against the device simulators")
    master_faults: tuple[FaultConfig, ...] = spec(
        (), doc="faults the master's device simulators inject, at_s from the run's start (not with 'plant')")
    slave_faults: tuple[FaultConfig, ...] = spec(
        (), doc="faults the slave's device simulators inject, at_s from the run's start (not with 'plant')")
    plant: PlantParams = field(default_factory=PlantParams)
    link: SimLinkParams = field(default_factory=SimLinkParams)
    passivity: SimPassivityParams = field(default_factory=SimPassivityParams)
    operator: ArmImpedance = field(default_factory=ArmImpedance)
    jr3_master: Jr3Params = field(default_factory=Jr3Params)
    jr3_slave: Jr3Params = field(default_factory=Jr3Params)
    # object parameters; the scenario places them relative to the slave tool's start
    sponge: SpongeParams = field(default_factory=SpongeParams)
    cone: ConeParams = field(default_factory=ConeParams)
    screw: ScrewParams = field(default_factory=ScrewParams)

    def __post_init__(self):
        if self.hardware == "plant" and (self.master_faults or self.slave_faults):
            raise ValueError("master_faults, slave_faults: the device simulators inject them; allowed only with "
                             "hardware = 'io_board' or 'can' (hardware = 'plant')")
