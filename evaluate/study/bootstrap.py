"""The study's 95 % intervals: one hierarchical bootstrap for success and for prediction error.

Tasks are strata (each kept, each weighing the same in the mean). Within a task, each bootstrap
replicate draws the training seeds with replacement, then, for each drawn seed, its evaluation
episodes with replacement (success: the episodes of every evaluation seed of that training seed,
pooled; prediction error: the cell's value redrawn from its own interval over test episodes, a
normal approximation, since the record keeps per-cell intervals, not per-episode errors). The
point estimate is the mean over tasks of the mean over seeds of each seed's mean. With one seed
only the episodes are resampled; with three, the seed draw is coarse (27 combinations), which the
report says where it states the rule.
"""

from __future__ import annotations

import numpy as np

REPLICATES = 2000
"""Bootstrap replicates per interval."""
Z95 = 1.959963984540054
"""The normal quantile of a two-sided 95 % interval (a cell's interval half-width / Z95: its sd)."""


def _episode_draws(values: np.ndarray):
    """Bootstrap means of one seed's episodes, for a block of draws of the given shape."""
    values = np.asarray(values, float)

    def draw(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        return values[rng.integers(len(values), size=(*shape, len(values)))].mean(axis=-1)

    return draw


def _normal_draws(value: float, sd: float):
    """One seed's value redrawn from its own interval (sd 0 when it has none)."""
    sd = 0.0 if not np.isfinite(sd) else sd

    def draw(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        return value + sd * rng.standard_normal(shape)

    return draw


def _task_replicates(draws: list, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` replicates of one task's mean over seeds: seeds drawn with replacement, then each
    drawn seed's own resample (one independent resample per slot)."""
    k = len(draws)
    pick = rng.integers(k, size=(n, k))
    blocks = np.stack([d(rng, (n, k)) for d in draws])  # (seed, replicate, slot)
    return np.take_along_axis(blocks, pick[None], axis=0)[0].mean(axis=1)


def hierarchical(tasks: dict, seed: int = 0, n: int = REPLICATES) -> tuple[float, float, float]:
    """Mean and 95 % percentile interval; ``tasks``: task -> list of (point, draw) per training seed."""
    tasks = {t: s for t, s in tasks.items() if s}
    if not tasks:
        return float("nan"), float("nan"), float("nan")
    value = float(np.mean([np.mean([p for p, _ in seeds]) for seeds in tasks.values()]))
    rng = np.random.default_rng(seed)
    reps = np.mean([_task_replicates([d for _, d in seeds], rng, n) for seeds in tasks.values()], axis=0)
    lo, hi = np.percentile(reps, [2.5, 97.5])
    return value, float(min(lo, value)), float(max(hi, value))


def success_ci(episodes, metric: str, seed: int = 0) -> tuple[float, float, float]:
    """:func:`hierarchical` over a frame of episodes (columns task, seed, ``metric``); NaN bounds
    when a seed has fewer than two episodes (nothing to resample)."""
    tasks = {}
    for task, g in episodes.groupby("task"):
        per_seed = [s[metric].to_numpy(float) for _, s in g.groupby("seed")]
        if min(len(x) for x in per_seed) < 2:
            value = float(np.mean([x.mean() for x in per_seed]))
            return value, float("nan"), float("nan")
        tasks[task] = [(float(x.mean()), _episode_draws(x)) for x in per_seed]
    return hierarchical(tasks, seed)


def error_ci(cells, seed: int = 0) -> tuple[float, float, float]:
    """:func:`hierarchical` over per-cell errors (columns task, seed, value, ci_low, ci_high); NaN
    bounds when there is one seed and no cell has its own interval (a reference)."""
    tasks = {}
    for task, g in cells.groupby("task"):
        per_seed = g.groupby("seed")[["value", "ci_low", "ci_high"]].mean()
        sd = (per_seed.ci_high - per_seed.ci_low) / (2 * Z95)
        tasks[task] = [(float(v), _normal_draws(float(v), float(s))) for v, s in zip(per_seed.value, sd, strict=True)]
    value, lo, hi = hierarchical(tasks, seed)
    lone = cells.seed.nunique() < 2 and not np.isfinite(cells.ci_low.to_numpy(float)).any()
    return (value, float("nan"), float("nan")) if lone else (value, lo, hi)
