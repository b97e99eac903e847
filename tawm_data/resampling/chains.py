"""Chains: maximal runs of exact Δt-steps i, i+k, i+2k, ... within one recorded episode
(docs/design.md §5), how episode-shaped exports cut a recording; every exact transition at Δt is
in exactly one.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from tawm_data.common.units import format_ms
from tawm_data.resampling.resample import Dataset

EPISODE_CUT = "maximal chains of exact dt-steps within one recorded episode (hold boundaries off the dt grid cut them)"


def chains(ds: Dataset, k: int, min_steps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(first row, number of Δt-steps) of every maximal chain of exact k-step transitions.

    Row i starts an exact step iff ``rem[i] >= k``; i and i+k are in one chain iff both do.
    Laying the rows out as k columns (one per phase i mod k) makes chains runs of True.
    """
    valid = ds.rem >= k
    n = len(valid)
    padded = np.zeros((-(-n // k) + 1) * k, dtype=bool)  # an all-False last row ends every column
    padded[:n] = valid
    by_phase = padded.reshape(-1, k).T.ravel()
    row_of = np.arange(len(padded)).reshape(-1, k).T.ravel()
    edge = np.diff(by_phase.astype(np.int8), prepend=np.int8(0))
    first, last = np.flatnonzero(edge == 1), np.flatnonzero(edge == -1)
    start, steps = row_of[first], last - first
    keep = steps >= min_steps
    order = np.argsort(start[keep], kind="stable")  # chains in recording order
    return start[keep][order].astype(np.int64), steps[keep][order].astype(np.int64)


def chain_rows(start: int, steps: int, k: int) -> np.ndarray:
    """The store rows of a chain's observations (steps + 1 of them)."""
    return start + k * np.arange(steps + 1, dtype=np.int64)


def whole_episodes(ds: Dataset, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(first row, Δt-steps) of the chains that run from an episode's reset to its last full
    Δt-step: whole recorded episodes at Δt = k·h."""
    start, steps = chains(ds, k)
    episode = ds.episode_of_row[start]
    full = (ds.ends[episode] - 1 - ds.starts[episode]) // k
    keep = (start == ds.starts[episode]) & (steps == full)
    return start[keep], steps[keep]


CHAIN_BINS = ((1, 1), (2, 9), (10, 99), (100, None))
"""Chain lengths (Δt-steps) that ``chain_histogram`` counts transitions in."""


def chain_histogram(steps: np.ndarray) -> dict[str, int]:
    """Transitions in chains of each length bin, and ``episode_loader_keeps``: L - 1 of a chain's
    L, what d3rlpy's or D4RL's loader keeps of a ``--shape transitions`` file."""
    out = {}
    for lo, hi in CHAIN_BINS:
        inside = (steps >= lo) & (steps <= hi) if hi is not None else steps >= lo
        label = f"in_chains_{lo}" if lo == hi else f"in_chains_{lo}-{hi}" if hi else f"in_chains_{lo}+"
        out[label] = int(steps[inside].sum())
    out["episode_loader_keeps"] = int((steps - 1).sum())
    return out


def chain_table(ds: Dataset, ks: list[int]) -> pd.DataFrame:
    """Per Δt = k·h: chains, their length histogram, whole episodes and their share of transitions."""
    rows = []
    for k in ks:
        start, steps = chains(ds, k)
        whole = whole_episodes(ds, k)[1]
        total = int(steps.sum())
        rows.append({"dt_ms": round(k * ds.physics_dt * 1000, 6), "chains": len(start),
                     "transitions": total, **chain_histogram(steps),
                     "whole_episodes": len(whole), "in_whole_episodes": int(whole.sum()),
                     "whole_pct": round(100.0 * whole.sum() / total, 1) if total else 0.0})
    return pd.DataFrame(rows)


def fixed_rate_advice(records: list[dict]) -> list[str]:
    """Advice per Δt where most chains are one step and no episode is whole: how to record for it."""
    lines = []
    for r in records:
        # A fixed 25 ms store's 12.5 ms chains are mostly one step too (off-phase), but it has whole episodes.
        if r["chains"] and 2 * r["in_chains_1"] > r["chains"] and r["whole_episodes"] == 0:
            dt = format_ms(r["dt_ms"] / 1000)
            lines.append(
                f"at {dt} {100 * r['in_chains_1'] / r['chains']:.0f} % of the {r['chains']:,} chains are one step "
                f"long and {r['whole_pct']:g} % of the transitions are in whole episodes: for an agent acting every "
                f"{dt}, record with python -m tawm_data.collect --schedule fixed --max-hold {dt} and export "
                "--shape episodes (docs/offline-rl.md)")
    return lines
