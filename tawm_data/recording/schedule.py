"""Hold schedules: how long each action is held, so which Δt have exact transitions and sequences.

``loguniform`` draws holds on [h, max_hold]; ``grid`` one grid period per episode; ``fixed`` every
hold max_hold (a fixed-rate agent's data); ``aligned`` (default) blocks of 8-16 holds at 20, 30
and 50 ms, which every shorter grid Δt divides; ``mixed`` blocks of 0.3-0.6 s through loguniform
and every grid period; ``period`` one drawn period per episode, as the paper's agents
(:class:`PeriodDraw`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tawm_data.common.errors import UserError

SCHEDULES = ("mixed", "aligned", "loguniform", "grid", "fixed", "period")
WHOLE_PERIODS = ("fixed", "grid", "period")
"""Schedules whose episodes are whole control periods, so a length in decisions means something."""
GRID_MS = (0.5, 1.0, 2.5, 5.0, 10.0, 12.5, 20.0, 25.0, 30.0, 50.0)  # 25 ms: the fixed-Δt baseline (docs/design.md §1)
ALIGNED_MS = (20.0, 30.0, 50.0)  # every grid period below divides one of them
ALIGNED_HOLDS = (8, 16)  # holds per aligned block (inclusive)
BLOCK_S = (0.3, 0.6)  # 11 blocks (log-uniform + 10 periods) average 4.95 s: a whole cycle fits a 6.25 s episode


def grid_periods(physics_dt: float, max_hold: float) -> list[int]:
    """Grid periods (in physics steps) that are exact multiples of h, up to ``max_hold``."""
    out = []
    for ms in GRID_MS:
        k = round(ms / 1000 / physics_dt)
        if k >= 1 and abs(k * physics_dt - ms / 1000) < 1e-12 and k * physics_dt <= max_hold + 1e-12:
            out.append(k)
    return sorted(set(out)) or [1]


def _loguniform(n_steps: int, k_max: int, rng: np.random.Generator) -> np.ndarray:
    draws = np.exp(rng.uniform(0.0, np.log(k_max), size=n_steps)) if k_max > 1 else np.ones(n_steps)
    return np.clip(np.rint(draws), 1, k_max).astype(np.int64)


def _fit(holds: np.ndarray, n_steps: int) -> np.ndarray:
    """Cut ``holds`` so they sum to exactly ``n_steps``."""
    ends = np.cumsum(holds)
    n = int(np.searchsorted(ends, n_steps)) + 1
    out = holds[:n].copy()
    out[-1] -= int(ends[n - 1] - n_steps)
    return out


def _mixed(n_steps: int, physics_dt: float, periods: list[int], k_max: int, rng: np.random.Generator) -> np.ndarray:
    order = ["loguniform", *rng.permutation(periods).tolist()]
    holds, total, i = [], 0, 0
    while total < n_steps:
        block = int(round(rng.uniform(*BLOCK_S) / physics_dt))
        kind = order[i % len(order)]
        if kind == "loguniform":
            part = _fit(_loguniform(block, k_max, rng), block)
        else:
            part = np.full(-(-block // kind), kind, dtype=np.int64)
        holds.append(part)
        total += int(part.sum())
        i += 1
    return _fit(np.concatenate(holds), n_steps)


def _aligned(n_steps: int, periods: list[int], rng: np.random.Generator) -> np.ndarray:
    order = rng.permutation(periods).tolist()
    holds, total, i = [], 0, 0
    while total < n_steps:
        k = order[i % len(order)]
        part = np.full(int(rng.integers(ALIGNED_HOLDS[0], ALIGNED_HOLDS[1] + 1)), k, dtype=np.int64)
        holds.append(part)
        total += int(part.sum())
        i += 1
    return _fit(np.concatenate(holds), n_steps)


def aligned_periods(physics_dt: float, max_hold: float) -> list[int]:
    """The aligned schedule's periods (physics steps): the grid's 20/30/50 ms up to ``max_hold``,
    else the longest grid period that fits."""
    periods = grid_periods(physics_dt, max_hold)
    long = [k for k in periods if any(abs(k * physics_dt - ms / 1000) < 1e-12 for ms in ALIGNED_MS)]
    return long or periods[-1:]


def draw_holds(kind: str, n_steps: int, physics_dt: float, max_hold: float, rng: np.random.Generator) -> tuple[np.ndarray, str]:
    """Hold lengths in physics steps summing to ``n_steps``, and the episode's schedule label."""
    if kind == "period":  # its length follows from the period it draws
        raise UserError("the period schedule draws its episode's length: call episode_holds")
    if kind not in SCHEDULES:
        raise UserError(f"unknown schedule {kind!r}: use one of {', '.join(SCHEDULES)}")
    k_max = max(1, int(round(max_hold / physics_dt)))
    if kind == "fixed":
        if abs(k_max * physics_dt - max_hold) > 1e-9 * max(max_hold, 1e-3):
            raise UserError(f"--schedule fixed holds every action for --max-hold, which must be a whole multiple of "
                            f"h = {physics_dt * 1e3:g} ms (got {max_hold * 1e3:g} ms)")
        return _fit(np.full(-(-n_steps // k_max), k_max, dtype=np.int64), n_steps), f"fixed:{k_max}"
    if kind == "aligned":
        return _aligned(n_steps, aligned_periods(physics_dt, max_hold), rng), "aligned"
    periods = grid_periods(physics_dt, max_hold)
    if kind == "grid":
        k = int(rng.choice(periods))
        return _fit(np.full(-(-n_steps // k), k, dtype=np.int64), n_steps), f"grid:{k}"
    if kind == "loguniform":
        return _fit(_loguniform(n_steps, k_max, rng), n_steps), "loguniform"
    return _mixed(n_steps, physics_dt, periods, k_max, rng), "mixed"


@dataclass(frozen=True)
class PeriodDraw:
    """The ``period`` schedule's draw of one control period per episode, and episode lengths in decisions."""

    low: float = 0.01
    """Shortest period, seconds."""
    high: float = 0.5
    """Longest period, seconds."""
    draw: str = "loguniform"
    """loguniform or uniform on [low, high], snapped to a multiple of h; or choice among ``periods``."""
    periods: tuple[float, ...] = field(default_factory=tuple)
    """The periods of ``choice``, seconds (each equally likely)."""
    decisions: int = 0
    """Decisions per episode (0: the episode's duration alone); an episode is never shorter than its duration."""

    def period_steps(self, h: float, rng: np.random.Generator) -> int:
        """One episode's period in physics steps."""
        if self.draw == "choice":
            return int(round(self.periods[int(rng.integers(len(self.periods)))] / h))
        k_lo, k_hi = max(1, math.ceil(self.low / h - 1e-9)), max(1, math.floor(self.high / h + 1e-9))
        if self.draw == "uniform":
            value = rng.uniform(k_lo, k_hi)
        else:
            value = math.exp(rng.uniform(math.log(k_lo), math.log(k_hi)))
        return int(np.clip(round(value), k_lo, k_hi))

    def longest(self) -> float:
        """The longest period it can draw, seconds."""
        return max(self.periods) if self.draw == "choice" else self.high


def episode_steps(duration: float, h: float, k: int, decisions: int) -> int:
    """Physics steps of an episode: its duration, or with ``decisions`` > 0 that many periods of k
    steps but never fewer than cover the duration."""
    n_steps = max(1, round(duration / h))
    if decisions <= 0:
        return n_steps
    return k * max(decisions, -(-n_steps // k))


def _one_period(kind: str, h: float, max_hold: float, rng: np.random.Generator, period: PeriodDraw) -> tuple[int, str]:
    if kind == "period":
        k = period.period_steps(h, rng)
    elif kind == "grid":
        k = int(rng.choice(grid_periods(h, max_hold)))
    else:
        k = max(1, int(round(max_hold / h)))
    return k, f"{kind}:{k}"


def episode_holds(kind: str, duration: float, h: float, max_hold: float, rng: np.random.Generator,
                  period: PeriodDraw | None = None) -> tuple[np.ndarray, str]:
    """An episode's hold lengths (physics steps; their sum is its length) and its schedule label."""
    period = period or PeriodDraw()
    if kind == "period" or (period.decisions > 0 and kind in WHOLE_PERIODS):
        k, label = _one_period(kind, h, max_hold, rng, period)
        n_steps = episode_steps(duration, h, k, period.decisions)
        return _fit(np.full(-(-n_steps // k), k, dtype=np.int64), n_steps), label
    return draw_holds(kind, max(1, round(duration / h)), h, max_hold, rng)


def period_of(label: str) -> int | None:
    """The period (physics steps) of an episode whose schedule label names one, else None."""
    name, _, k = str(label).partition(":")
    return int(k) if name in WHOLE_PERIODS and k.isdigit() else None
