"""Configuration of the lockstep simulation (config/sim.toml): plants, sensors, link, operator, objects."""

from __future__ import annotations

from dataclasses import dataclass, field

from teleop.link.freshness import LossPolicy
from teleop.schema import spec
from teleop.sim_hw.environment_cone import ConeParams
from teleop.sim_hw.environment_screw import ScrewParams
from teleop.sim_hw.environment_sponge import SpongeParams
from teleop.sim_hw.jr3_model import Jr3Params
from teleop.sim_hw.operator import ArmImpedance
from teleop.sim_hw.robot_plant import PlantParams


@dataclass(frozen=True, kw_only=True)
class SimLinkParams:
    """The in-memory link between the two sides, and the graded reaction to its loss (DESIGN.md section 7)."""

    delay_cycles: int = spec(1, ge=1, le=1000, doc="one-way delay of the exchange itself, each direction [control cycles]")
    delay_ms: float = spec(0.0, ge=0, le=1000, doc="the network's one-way latency on top, each direction [ms]")
    jitter_ms: float = spec(0.0, ge=0, le=1000, doc="each packet's extra latency, uniform in [0, jitter_ms] (reorders)")
    loss_probability: float = spec(0.0, ge=0, lt=1, doc="independent loss of each packet")
    damping_after_ms: float = spec(10.0, gt=0, doc="newest command held this long, then the slave adds damping")
    hold_ms: float = spec(20.0, gt=0, doc="newest command used this long, then the safe stop: the slave holds (link lost)")
    fade_ms: float = spec(50.0, gt=0, doc="the master fades the displayed force to zero over this, from damping_after_ms")
    damping_n_m_s_per_rad: float = spec(5.0, ge=0, doc="joint damping the slave adds from damping_after_ms")

    def __post_init__(self):
        if self.damping_after_ms > self.hold_ms:
            raise ValueError(f"link.damping_after_ms = {self.damping_after_ms}: allowed <= link.hold_ms ({self.hold_ms})")

    def policy(self) -> LossPolicy:
        """The graded reaction these settings describe (the nodes read theirs from config/link.toml)."""
        return LossPolicy(damping_after_ms=self.damping_after_ms, stop_after_ms=self.hold_ms, fade_ms=self.fade_ms,
                          damping_n_m_s_per_rad=self.damping_n_m_s_per_rad)


@dataclass(frozen=True, kw_only=True)
class SimPassivityParams:
    """The switch of the two-port passivity layer for the simulation (the rest of its settings: the sides')."""

    enabled: bool = spec(False, doc="the layer on both sides in the simulation, whatever the sides' configs say")


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    substeps: int = spec(10, ge=1, le=100, doc="plant sub-steps per control cycle")
    seed: int = spec(0, ge=0, doc="seed of every random source (noise, loss)")
    velocity_cutoff_hz: float = spec(
        200.0, gt=0, doc="slave's joint velocity estimate: filtered encoder difference (the master's: its "
        "joint_control.velocity_cutoff_hz)")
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
