"""`--set section.key=value` overrides applied to the TOML tables before they are validated.

The value is read as a TOML value (numbers, booleans, arrays, quoted strings); a bare word is taken as a
string. Keys starting with `master.` or `slave.` go to that side's config, all others to the simulation's.
Validation happens afterwards, in the loader, so an unknown key or an out-of-range value is reported by the
same code and in the same words as a bad file (naming the key and what is allowed).
"""

from __future__ import annotations

import copy
import tomllib

from teleop.errors import ConfigError

SIDES = ("master", "slave")


def parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(tables: dict[str, dict], sets: list[str], default: str = "sim") -> dict[str, dict]:
    """Copies of `tables` ({'master': ..., 'slave': ..., 'sim': ...}) with each `a.b.c=value` applied."""
    out = {name: copy.deepcopy(table) for name, table in tables.items()}
    for item in sets:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key or any(not part for part in key.split(".")):
            raise ConfigError(f"--set {item!r}: expected section.key=value, e.g. link.delay_cycles=3")
        parts = key.split(".")
        target = default
        if parts[0] in SIDES and parts[0] in out:
            target, parts = parts[0], parts[1:]
        if not parts:
            raise ConfigError(f"--set {item!r}: expected {target}.section.key=value")
        table = out[target]
        for part in parts[:-1]:
            node = table.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {item!r}: {part} is a value, not a section")
            table = node
        table[parts[-1]] = parse_value(text.strip())
    return out
