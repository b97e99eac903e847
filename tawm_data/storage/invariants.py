"""Invariants of one array of a store's visible rows (docs/design.md §4).

Every reader checks the arrays it loads (``Store.data``) and ``verify`` checks all of them, so a
store with NaN frames or out-of-range actions is refused before a model trains or is scored on it.
Only NumPy here: ``store`` and ``integrity`` both import this module.
"""

from __future__ import annotations

import numpy as np

ACTION_LIMIT = 1.0  # actions are clipped to [-1, 1] before they are recorded (physics.clip_action)


def last_rows(ends: np.ndarray, n_rows: int) -> np.ndarray:
    """Boolean mask of each episode's last row."""
    mask = np.zeros(n_rows, dtype=bool)
    mask[np.asarray(ends, dtype=np.int64) - 1] = True
    return mask


def _where(bad: np.ndarray, ends: np.ndarray) -> str:
    rows = np.flatnonzero(bad)
    episode = int(np.searchsorted(ends, rows[0], side="right"))
    return f"{len(rows)} rows (first: row {rows[0]}, episode {episode})"


def array_problems(key: str, values: np.ndarray, ends: np.ndarray) -> list[str]:
    """Problems of ``data/<key>``'s visible rows, one sentence each (empty: it is sound)."""
    values = np.asarray(values)
    if len(values) == 0:
        return []
    flat = values.reshape(len(values), -1)
    if key in ("sim_state", "frame", "time"):
        bad = ~np.isfinite(flat).all(axis=1)
        return [f"data/{key} has non-finite values at {_where(bad, ends)}"] if bad.any() else []
    is_last = last_rows(ends, len(values))
    if key == "action":
        problems = []
        nan_rows = np.isnan(flat).any(axis=1)
        if not np.array_equal(nan_rows, is_last):
            bad = np.flatnonzero(nan_rows != is_last)[:3]
            problems.append(f"data/action is NaN exactly on episodes' last rows except at rows {bad.tolist()}")
        inside = flat[~nan_rows]
        out = ~(np.isfinite(inside) & (np.abs(inside) <= ACTION_LIMIT)).all(axis=1)
        if out.any():
            problems.append(f"data/action has {int(out.sum())} rows outside [-1, 1] or infinite")
        return problems
    if key == "hold" and (not np.all(values[is_last] == -1) or np.any(values[~is_last] < 0)):
        return ["data/hold must be -1 on each episode's last row and >= 0 elsewhere"]
    return []


def meta_problems(key: str, values: np.ndarray) -> list[str]:
    """Problems of ``meta/<key>`` (the goal and layout enter every observation and reset)."""
    if key in ("goal", "rand_vec") and len(values) and not np.isfinite(values).all():
        bad = ~np.isfinite(np.asarray(values).reshape(len(values), -1)).all(axis=1)
        return [f"meta/{key} has non-finite values in {int(bad.sum())} episodes (first: {int(np.argmax(bad))})"]
    return []
