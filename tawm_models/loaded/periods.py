"""Δt as models see it (:class:`Period`), the whole-multiple test and a fixed-Δt model's modes."""

from __future__ import annotations

import math
from dataclasses import dataclass

from tawm_data.common.errors import UserError
from tawm_data.common.units import steps_of

TOLERANCE = 1e-9
"""Relative tolerance of Δt / Δt_train against a whole number (the only one)."""
ADJUST_RULES = ("round", "ceil")
"""How the adjusted mode counts applications: round (the project's default) or ceil (the authors')."""


@dataclass(frozen=True)
class Period:
    """A control period of ``k`` physics steps of ``h`` seconds."""

    k: int
    h: float

    @property
    def seconds(self) -> float:
        return self.k * self.h

    @classmethod
    def of(cls, seconds: float, h: float, what: str = "dt") -> Period:
        """The period of ``seconds`` on a grid of ``h`` (a UserError if h does not divide it)."""
        return cls(steps_of(seconds, h, what), h)


def seconds_of(dt: float | Period) -> float:
    return dt.seconds if isinstance(dt, Period) else float(dt)


def whole_multiple(dt: float | Period, train_dt: float) -> int:
    """n where Δt = n·Δt_train (n ≥ 1, within :data:`TOLERANCE`), else 0."""
    ratio = seconds_of(dt) / train_dt
    n = round(ratio)
    return n if n >= 1 and abs(ratio - n) <= TOLERANCE * n else 0


def divides(dt: float | Period, train_dt: float) -> bool:
    """Whether ``dt`` is a whole multiple of ``train_dt`` (else the adjusted mode is inexact)."""
    return whole_multiple(dt, train_dt) > 0


def adjusted_steps(dt: float | Period, train_dt: float, rule: str = "round") -> int:
    """Applications per step of ``dt`` in the adjusted mode: round, or ceil (the authors' planner)."""
    ratio = seconds_of(dt) / train_dt
    if check_rule(rule) == "ceil":
        return whole_multiple(dt, train_dt) or max(1, math.ceil(ratio))
    return max(1, round(ratio))


def check_rule(rule: str) -> str:
    """``rule`` if it is one of :data:`ADJUST_RULES`, else a UserError."""
    if rule not in ADJUST_RULES:
        raise UserError(f"unknown adjusted-mode rule {rule!r}: use one of {', '.join(ADJUST_RULES)}")
    return rule


@dataclass(frozen=True)
class Mode:
    """How a model steps at one Δt: ``name`` ("" for its own way, "direct", "adjusted"),
    ``applications`` per step, and whether Δt is a whole multiple of the training Δt."""

    name: str = ""
    applications: int = 1
    exact: bool = True


def fixed_modes(dt: float | Period, train_dt: float, rule: str = "round", direct: bool = True) -> list[Mode]:
    """A fixed-Δt model's modes at ``dt``: its own at Δt_train, else direct (where it has one)
    and adjusted."""
    n = whole_multiple(dt, train_dt)
    if n == 1:
        return [Mode()]
    adjusted = Mode("adjusted", adjusted_steps(dt, train_dt, rule), n > 0)
    return [Mode("direct", 1, n > 0), adjusted] if direct else [adjusted]
