"""The link's configuration (config/link.toml): each side's address and its peer's, the key file. Validated once
at load; addresses are resolved and the key file's mode checked then, not later. The graded reaction to loss is
each side's own (the `[link_loss]` section of config/master.toml and config/slave.toml): it is a side's behaviour,
which its core runs."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from teleop.errors import ConfigError
from teleop.link.address import parse_address
from teleop.link.auth import Tagger, load_key
from teleop.schema import build, spec


@dataclass(frozen=True, kw_only=True)
class LinkSideAddresses:
    bind: str = spec(doc="HOST:PORT this side receives on (0.0.0.0 for every interface)")
    peer: str = spec(doc="HOST:PORT of the other side; packets from any other address are dropped")


@dataclass(frozen=True, kw_only=True)
class LinkConfig:
    master: LinkSideAddresses = spec(doc="the master's addresses")
    slave: LinkSideAddresses = spec(doc="the slave's addresses")
    key_file: str | None = spec(None, doc="pre-shared key (mode 0600 or stricter): HMAC-SHA256 tags; none: CRC-32")


@dataclass(frozen=True)
class ResolvedSide:
    """One side's link, ready to open: addresses resolved, the tagger holding the key."""

    bind: tuple[str, int]
    peer: tuple[str, int]
    tagger: Tagger


def build_link_config(table: dict, path: Path | str) -> LinkConfig:
    """The validated link config of `table`, read from `path` (teleop.rt.config.load_link_config reads it).
    Every address must parse and resolve and the key file, if any, must be readable and private; else a
    ConfigError naming the file and key."""
    path = Path(path)
    cfg = build(LinkConfig, table, str(path))
    for side in ("master", "slave"):
        for key in ("bind", "peer"):
            parse_address(getattr(getattr(cfg, side), key), f"{path}: {side}.{key}", allow_port_zero=key == "bind")
    if cfg.key_file is not None:
        load_key(_relative(cfg.key_file, path))
    return cfg


def resolve_side(cfg: LinkConfig, side: str, path: Path | str = ".") -> ResolvedSide:
    """The link of `side` ('master' or 'slave') of a loaded config; the key file is read here."""
    if side not in ("master", "slave"):
        raise ConfigError(f"link side = {side!r}: allowed 'master', 'slave'")
    addresses = getattr(cfg, side)
    key = load_key(_relative(cfg.key_file, Path(path))) if cfg.key_file is not None else None
    return ResolvedSide(parse_address(addresses.bind, f"{side}.bind", allow_port_zero=True),
                        parse_address(addresses.peer, f"{side}.peer"), Tagger(key))


def _relative(key_file: str, config_path: Path) -> Path:
    p = Path(key_file)
    return p if p.is_absolute() else config_path.parent / p
