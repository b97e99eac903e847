"""``python -m tawm_data.inspect STORE [--json]``: what a store holds, per Δt, and whether it verifies.

Per Δt (default: the hold schedules' grid) it counts exact transitions and sequences
(docs/design.md §5), chains and whole episodes, with advice for a fixed-rate agent; then the
episodes, h, task, versions and the verdict of :func:`tawm_data.storage.integrity.verify` (exit 1
if it fails).
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import tyro

from tawm_data.common.errors import UserError, cli_main
from tawm_data.common.units import SecondsList, format_ms
from tawm_data.recording.schedule import GRID_MS, period_of
from tawm_data.resampling.chains import chain_table, fixed_rate_advice
from tawm_data.resampling.resample import Dataset
from tawm_data.storage.integrity import verify
from tawm_data.storage.store import Store

DEFAULT_GRID = [ms / 1000 for ms in GRID_MS]
PERIOD_BANDS_MS = (0.0, 10.0, 25.0, 50.0, 100.0, 200.0, 300.0, 500.0, np.inf)
"""Edges of the control-period bands that episodes of one period each are counted in (left-closed)."""


@dataclass
class InspectConfig:
    """Print a store's exact transitions and sequences per Δt, its episodes, and its integrity."""

    store: tyro.conf.Positional[Path]
    """The store to inspect (made by python -m tawm_data.collect)."""
    json: bool = False
    """Print one JSON object instead of the table (for machines)."""
    length: int = 4
    """Observations per sequence (L-1 Δt-steps): 4 = TD-MPC2's horizon 3 + 1."""
    dt: SecondsList = field(default_factory=lambda: list(DEFAULT_GRID))
    """Δt values to report, with units; those that are not a multiple of h are skipped."""


def _divides(dt: float, h: float) -> bool:
    k = round(dt / h)
    return k >= 1 and abs(k * h - dt) <= 1e-9 * max(1.0, dt)


def dt_table(ds: Dataset, grid: list[float], length: int) -> pd.DataFrame:
    """One row per Δt of ``grid`` that h divides: transitions, sequences, episodes with sequences."""
    rows = []
    for dt in sorted(set(grid)):
        if not _divides(dt, ds.physics_dt):
            continue
        k = ds.k_of(dt)
        seq = ds.sequence_mask(k, length - 1)
        rows.append({
            "dt_ms": round(dt * 1000, 6),
            "k": k,
            "transitions": int(ds.sequence_mask(k, 1).sum()),
            "sequences": int(seq.sum()),
            "episodes": int(len(np.unique(ds.episode_of_row[seq]))),
        })
    return pd.DataFrame(rows, columns=["dt_ms", "k", "transitions", "sequences", "episodes"])


def episode_summary(store: Store) -> dict[str, Any]:
    """Episode count, durations, and per behaviour kind the episodes and how many succeeded."""
    # zarr returns NumPy's variable-width StringDType, which cannot be cast to a fixed-width str
    policy = np.array([str(p) for p in store.meta("policy")], dtype=object)
    success = store.meta("success").astype(bool)
    by_policy = {p: {"episodes": int((policy == p).sum()), "success": int(success[policy == p].sum())}
                 for p in sorted(set(policy.tolist()))}
    steps = store.episode_ends - store.episode_starts() - 1
    seconds = steps * store.physics_dt if len(steps) else np.zeros(1)
    return {
        "count": store.n_episodes,
        "success": int(success.sum()),
        "duration_s": {"min": float(seconds.min()), "max": float(seconds.max())},
        "policy": by_policy,
        "schedule": dict(sorted(Counter(str(v).partition(":")[0] for v in store.meta("schedule")).items())),
        "period_bands": period_bands(store),
    }


def period_bands(store: Store) -> dict[str, int]:
    """Episodes per control-period band, for the episodes that hold one period throughout (period, fixed, grid)."""
    ks = [period_of(v) for v in store.meta("schedule")]
    ms = pd.Series([k * store.physics_dt * 1000 for k in ks if k is not None], dtype=float)
    if ms.empty:
        return {}
    bands = pd.cut(ms, PERIOD_BANDS_MS, right=False)
    counts = bands.value_counts(sort=False)
    return {f"{b.left:g}-{b.right:g} ms": int(n) for b, n in counts.items() if n}


def inspect_store(cfg: InspectConfig) -> dict[str, Any]:
    """Everything the command prints, as one JSON-able dict."""
    if cfg.length < 2:
        raise UserError(f"--length {cfg.length} is too short: a sequence needs at least 2 observations")
    if not cfg.store.exists():
        raise UserError(f"{cfg.store} does not exist: give the path of a store made by tawm_data.collect")
    store = Store(cfg.store, checked=False)  # report problems, do not refuse
    problems = verify(store)
    report: dict[str, Any] = {
        "store": str(cfg.store), "task": store.task, "physics_dt_ms": store.physics_dt * 1000,
        "rows": store.n_rows, "episodes": episode_summary(store),
        "versions": store.attrs.get("versions", {}), "git_commit": store.attrs.get("git_commit", "unknown"),
        "sequence_length": cfg.length, "dt": [],
        "integrity": {"ok": not problems, "problems": problems},
    }
    skipped = [format_ms(d) for d in cfg.dt if not _divides(d, store.physics_dt)]
    report["dt_skipped"] = skipped
    if store.n_episodes:
        try:
            ds = Dataset(store)
        except Exception as err:  # a corrupted chunk: the verdict above already says so
            report["dt_error"] = f"{type(err).__name__}: {err}"
        else:
            report["dt"] = dt_table(ds, cfg.dt, cfg.length).to_dict(orient="records")
            report["chains"] = chain_table(ds, [r["k"] for r in report["dt"]]).to_dict(orient="records")
            report["advice"] = fixed_rate_advice(report["chains"])
    return report


def render(report: dict[str, Any]) -> str:
    """The human-readable form of :func:`inspect_store`'s report."""
    ep = report["episodes"]
    pol = ", ".join(f"{p} {v['episodes']} ({v['success']} succeeded)" for p, v in ep["policy"].items())
    sched = ", ".join(f"{s} {n}" for s, n in ep["schedule"].items())
    bands = ", ".join(f"{b} {n}" for b, n in ep.get("period_bands", {}).items())
    vers = ", ".join(f"{k} {v}" for k, v in report["versions"].items())
    lo, hi = ep["duration_s"]["min"], ep["duration_s"]["max"]
    lines = [
        f"store   {report['store']}",
        f"task    {report['task']}   h = {report['physics_dt_ms']:g} ms   rows {report['rows']:,}",
        f"episodes {ep['count']} ({ep['success']} succeeded), "
        + (f"{lo:g} s each" if lo == hi else f"{lo:g}-{hi:g} s long"),
        f"policy  {pol or '-'}",
        f"holds   {sched or '-'}",
        *([f"periods {bands} (episodes per control-period band)"] if bands else []),
        f"versions {vers or '-'}   commit {report['git_commit']}",
        "",
    ]
    L = report["sequence_length"]
    if report["dt"]:
        table = pd.DataFrame(report["dt"]).rename(columns={
            "dt_ms": "dt [ms]", "transitions": "exact transitions",
            "sequences": f"sequences (L={L} obs, {L - 1} steps)", "episodes": "episodes with sequences"})
        lines += [table.to_string(index=False), "", CHAINS_HEADER, render_chains(report["chains"]), ""]
        lines += [*report["advice"], ""] if report["advice"] else []
    elif "dt_error" in report:
        lines += [f"no Δt counts: the rows cannot be read ({report['dt_error']})", ""]
    if report["dt_skipped"]:
        lines.append(f"skipped (not a multiple of h): {', '.join(report['dt_skipped'])}")
    problems = report["integrity"]["problems"]
    if problems:
        lines += [f"integrity FAIL: {len(problems)} problem(s)"] + [f"  - {p}" for p in problems]
    else:
        lines.append("integrity OK (invariants and sha256 manifest)")
    return "\n".join(lines)


CHAINS_HEADER = ("transitions per chain length L (a chain: consecutive exact Δt-steps in one episode). An "
                 "episode-based loader of a row-per-transition file keeps L-1 of a chain's L\n(export --shape "
                 "chains or episodes keeps all); whole episodes: chains from reset to end (--shape episodes), "
                 "the transitions in them, and their % of all")


def render_chains(records: list[dict[str, Any]]) -> str:
    """The chain-length table of :func:`tawm_data.resampling.chains.chain_table`, for people."""
    return pd.DataFrame(records).rename(columns=lambda c: c.replace("in_chains_", "L=").replace(
        "dt_ms", "dt [ms]").replace("episode_loader_keeps", "episode loader keeps").replace(
        "in_whole_episodes", "in them").replace("whole_episodes", "whole episodes").replace(
        "whole_pct", "%")).to_string(index=False)


@cli_main
def main() -> None:
    cfg = tyro.cli(InspectConfig)
    report = inspect_store(cfg)
    print(json.dumps(report, indent=2) if cfg.json else render(report))
    if not report["integrity"]["ok"]:
        raise SystemExit(1)  # a script sees the verdict, as with python -m tawm_data.verify


if __name__ == "__main__":
    main()
