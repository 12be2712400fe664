"""argparse types shared by the commands: numbers in a range and HOST:PORT, each error naming the option,
the value and what was allowed (argparse turns it into a usage error, exit code 2)."""

from __future__ import annotations

import argparse
import math


def number_option(option: str, low: float, high: float | None = None, low_open: bool = False):
    """A float option within [low, high] (low excluded with low_open)."""
    allowed = f"{'>' if low_open else '>='} {low:g}" + (f" and <= {high:g}" if high is not None else "")

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} = {text!r}: expected a number, allowed {allowed}") from None
        ok = math.isfinite(value) and (value > low if low_open else value >= low) and (high is None or value <= high)
        if not ok:
            raise argparse.ArgumentTypeError(f"{option} = {text!r}: allowed {allowed}")
        return value

    return parse


def address_option(option: str, allow_port_zero: bool = False):
    """A HOST:PORT option resolved to (ip, port)."""
    from teleop.errors import ConfigError
    from teleop.link.address import parse_address

    def parse(text: str) -> tuple[str, int]:
        try:
            return parse_address(text, option, allow_port_zero)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse
