"""The environments at the slave's tool tip, by name: 'free', 'sponge', 'cone', 'screw'.

Each model is a teleop.sim_hw.environment_base.Environment (one call per plant sub-step:
`wrench_on_tool(p, R, v, w, dt) -> (6,)`, the wrench ON the tool, world frame, about the tip). The TOML form is

    [environment]
    kind = "cone"
    [environment.cone]
    stiffness_n_per_m = 8.0e4

with one optional table per model; only the chosen kind's table is used.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from teleop.errors import ConfigError
from teleop.schema import spec
from teleop.sim_hw.environment_base import Environment, FreeSpace
from teleop.sim_hw.environment_cone import Cone, ConeParams
from teleop.sim_hw.environment_screw import Screw, ScrewParams
from teleop.sim_hw.environment_sponge import Sponge, SpongeParams

__all__ = [
    "ENVIRONMENTS", "Cone", "ConeParams", "Environment", "EnvironmentConfig", "FreeSpace", "Screw", "ScrewParams",
    "Sponge", "SpongeParams", "environment_from_config", "make_environment",
]

ENVIRONMENTS = {"free": (FreeSpace, None), "sponge": (Sponge, SpongeParams), "cone": (Cone, ConeParams),
                "screw": (Screw, ScrewParams)}


@dataclass(frozen=True, kw_only=True)
class EnvironmentConfig:
    kind: Literal["free", "sponge", "cone", "screw"] = spec("free", doc="the environment at the slave's tool")
    sponge: SpongeParams = field(default_factory=SpongeParams)
    cone: ConeParams = field(default_factory=ConeParams)
    screw: ScrewParams = field(default_factory=ScrewParams)


def make_environment(name: str, params=None) -> Environment:
    """A fresh environment model by name; params: that model's *Params (None = the documented defaults)."""
    if name not in ENVIRONMENTS:
        raise ConfigError(f"environment {name!r}: allowed {', '.join(repr(n) for n in ENVIRONMENTS)}")
    cls, params_cls = ENVIRONMENTS[name]
    if params_cls is None:
        if params is not None:
            raise ConfigError(f"environment 'free' takes no parameters, got {type(params).__name__}")
        return cls()
    if params is not None and not isinstance(params, params_cls):
        raise ConfigError(f"environment {name!r} takes {params_cls.__name__}, got {type(params).__name__}")
    return cls(params)


def environment_from_config(config: EnvironmentConfig) -> Environment:
    """The model `config.kind` with its table's parameters."""
    return make_environment(config.kind, getattr(config, config.kind, None) if config.kind != "free" else None)
