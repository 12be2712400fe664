"""The link's configuration (config/link.toml): each side's address and its peer's, the key file. Validated once
at load; addresses are resolved and the key file's mode checked then, not later. The graded reaction to loss is
each side's own (the `[link_loss]` section of config/master.toml and config/slave.toml): it is a side's behaviour,
which its core runs."""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from pathlib import Path

from teleop.errors import ConfigError
from teleop.link.address import bound_udp_socket, parse_address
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
    resolved = {f"{side}.{key}": parse_address(getattr(getattr(cfg, side), key), f"{path}: {side}.{key}",
                                               allow_port_zero=key == "bind")
                for side in ("master", "slave") for key in ("bind", "peer")}
    _check_distinct(cfg, resolved, path)
    if cfg.key_file is not None:
        load_key(_relative(cfg.key_file, path))
    return cfg


def _check_distinct(cfg: LinkConfig, resolved: dict[str, tuple[str, int]], path: Path) -> None:
    """A side whose peer is its own socket would hear only itself; two sides on one host cannot both bind one
    address (the second node would fail to start)."""
    for side in ("master", "slave"):
        own = getattr(cfg, side)
        if _reaches_itself(resolved[f"{side}.bind"], resolved[f"{side}.peer"]):
            raise ConfigError(f"{path}: {side}.peer = {own.peer!r} reaches {side}.bind = {own.bind!r}: the {side} "
                              "would send to itself; allowed: the other side's address")
    (m_ip, m_port), (s_ip, s_port) = resolved["master.bind"], resolved["slave.bind"]
    if _one_host(resolved) and m_port == s_port != 0 and (m_ip == s_ip or "0.0.0.0" in (m_ip, s_ip)):
        raise ConfigError(f"{path}: master.bind = {cfg.master.bind!r} and slave.bind = {cfg.slave.bind!r} are one "
                          "address on one host: the second node could not bind it; allowed: different ports")


def _reaches_itself(bind: tuple[str, int], peer: tuple[str, int]) -> bool:
    """Whether sending to `peer` from a socket bound at `bind` reaches that socket: the same port (not 0, any
    free one) at the same IP, or at loopback when bound on every interface (0.0.0.0)."""
    if bind[1] != peer[1] or bind[1] == 0:
        return False
    return bind[0] == peer[0] or (bind[0] == "0.0.0.0" and _this_host(peer[0]))


def _this_host(ip: str) -> bool:
    return ip == "0.0.0.0" or ipaddress.ip_address(ip).is_loopback


def _one_host(resolved: dict[str, tuple[str, int]]) -> bool:
    """Whether the file puts both sides on one host: a peer on loopback, or both bound to the same IP (not
    0.0.0.0, which two PCs may each bind)."""
    m_ip, s_ip = resolved["master.bind"][0], resolved["slave.bind"][0]
    return _this_host(resolved["master.peer"][0]) or _this_host(resolved["slave.peer"][0]) or m_ip == s_ip != "0.0.0.0"


def resolve_side(cfg: LinkConfig, side: str, path: Path | str = ".") -> ResolvedSide:
    """The link of `side` ('master' or 'slave') of a loaded config; the key file is read here."""
    if side not in ("master", "slave"):
        raise ConfigError(f"link side = {side!r}: allowed 'master', 'slave'")
    addresses = getattr(cfg, side)
    key = load_key(_relative(cfg.key_file, Path(path))) if cfg.key_file is not None else None
    return ResolvedSide(parse_address(addresses.bind, f"{side}.bind", allow_port_zero=True),
                        parse_address(addresses.peer, f"{side}.peer"), Tagger(key))


def bind_error(path: Path | str, side: str, local: tuple[str, int], exc: OSError) -> ConfigError:
    """The error of a side's socket that cannot be bound at its {side}.bind (another process has the port, the
    address is not this host's): one line naming the file, the key, the address and the system's reason."""
    return ConfigError(f"{path}: cannot receive on udp {local[0]}:{local[1]} ({side}.bind): {exc.strerror or exc}")


def check_bind(link: ResolvedSide, side: str, path: Path | str) -> None:
    """Bind the side's address and release it: bind_error now, before a node starts anything, rather than an
    OSError once its recorder runs."""
    try:
        bound_udp_socket(link.bind).close()
    except OSError as exc:
        raise bind_error(path, side, link.bind, exc) from None


def _relative(key_file: str, config_path: Path) -> Path:
    p = Path(key_file)
    return p if p.is_absolute() else config_path.parent / p
