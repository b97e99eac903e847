"""Time values with units, as every command line in the project takes them (docs/design.md §1).

A bare number is refused: a Δt read in the wrong unit is off by 1 000×.
"""

from __future__ import annotations

import re
from typing import Annotated

import tyro

from tawm_data.common.errors import UserError

_TIME_RE = re.compile(r"^\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(ms|s)\s*$")


def parse_time(text: str) -> float:
    """Parse ``"0.5ms"`` or ``"0.01s"`` into seconds."""
    match = _TIME_RE.match(str(text))
    if match is None:
        raise UserError(
            f"time value {text!r} needs a unit: write it like '12.5ms' or '0.0125s' "
            "(a bare number is refused, since milliseconds read as seconds are off by 1000x)"
        )
    value = float(match.group(1))
    if value < 0:
        raise UserError(f"time value {text!r} is negative: times are >= 0, e.g. '12.5ms'")
    return value / 1000.0 if match.group(2) == "ms" else value


def format_ms(seconds: float) -> str:
    """Seconds as a compact millisecond string: 0.0125 -> '12.5ms'."""
    return f"{seconds * 1000:.6g}ms"


def _from_cli(args: list[str]) -> float:
    return parse_time(args[0])


def _to_cli(value: float) -> list[str]:
    return [format_ms(value)]


_spec = tyro.constructors.PrimitiveConstructorSpec(
    nargs=1,
    metavar="TIME",
    instance_from_str=_from_cli,
    is_instance=lambda x: isinstance(x, float),
    str_from_instance=_to_cli,
)

Seconds = Annotated[float, _spec]
"""A time in seconds in code, written with a unit (``0.5ms``, ``0.01s``) on the command line."""


def _list_from_cli(args: list[str]) -> list[float]:
    return [parse_time(a) for a in args]


_list_spec = tyro.constructors.PrimitiveConstructorSpec(
    nargs="*",
    metavar="TIME [TIME ...]",
    instance_from_str=_list_from_cli,
    is_instance=lambda x: isinstance(x, list),
    str_from_instance=lambda xs: [format_ms(x) for x in xs],
)

SecondsList = Annotated[list[float], _list_spec]
"""A list of times in seconds, each written with a unit on the command line."""


def steps_of(dt: float, h: float, what: str = "dt") -> int:
    """The integer k with dt = k·h, or a UserError naming the nearest multiples."""
    if dt <= 0:
        raise UserError(f"{what} = {format_ms(dt)} must be positive, e.g. {format_ms(h)}")
    k = round(dt / h)
    if k < 1 or abs(k * h - dt) > 1e-9 * max(1.0, dt):
        lo = max(1, int(dt / h))
        raise UserError(
            f"{what} = {format_ms(dt)} is not a whole multiple of the physics step h = {format_ms(h)}; "
            f"use {format_ms(lo * h)} or {format_ms((lo + 1) * h)}"
        )
    return k
