"""The authors' logged success per task (edm-wang/TAWM), so their reference row can be read over
the tasks a profile runs rather than over their nine.

``authors_logs.csv`` (beside this file) is computed by :func:`build` from their repository's
``tawm/logs/mw-<task>/eval_multidt_{baseline,timeaware,timeaware_euler}_{1,2,3}.csv`` (one file
per training seed; 10 episodes per paper Δt, success at the last of 100 agent steps): the mean
over seeds of each seed's episode mean, per task, model and paper Δt.
"""

from __future__ import annotations

import io
import itertools
import subprocess
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from evaluate.study import tables

if TYPE_CHECKING:
    from evaluate.study.profiles import Profile

CSV = Path(__file__).with_name("authors_logs.csv")
SOURCE = "edm-wang/TAWM, tawm/logs/mw-<task>/eval_multidt_*_<seed>.csv"
"""Where the per-task values come from (the report names it)."""
FILES = {"baseline": "eval_multidt_baseline", "RK4": "eval_multidt_timeaware", "Euler": "eval_multidt_timeaware_euler"}
"""Model label -> log file stem in their repository."""
LABELS = {"baseline": "authors: fixed-Δt baseline", "RK4": "authors: time-aware RK4", "Euler": "authors: time-aware Euler"}
"""Model label -> the row label the report uses (evaluate.closed_loop.report.PAPER_REFERENCE's)."""


def _show(git_dir: Path, path: str) -> str | None:
    res = subprocess.run(["git", "-C", str(git_dir), "show", f"HEAD:{path}"], capture_output=True, text=True)
    return res.stdout if res.returncode == 0 else None


def build(git_dir: Path, tasks: tuple[str, ...]) -> pd.DataFrame:
    """The per-task table from a clone (or bare git dir) of their repository; ``tasks``: v3 names."""
    frames = []
    for task in tasks:
        for model, stem in FILES.items():
            for seed in (1, 2, 3):
                text = _show(git_dir, f"tawm/logs/mw-{task.removesuffix('-v3')}/{stem}_{seed}.csv")
                if text is not None:
                    df = pd.read_csv(io.StringIO(text))
                    frames.append(df.assign(task=task, model=model, seed=seed))
    logs = pd.concat(frames, ignore_index=True)
    logs["paper_dt_ms"] = (logs.Timestep * 1000).round(3)
    per_seed = logs.groupby(["model", "task", "paper_dt_ms", "seed"]).Success.agg(["mean", "size"]).reset_index()
    return (per_seed.groupby(["model", "task", "paper_dt_ms"])
            .agg(success=("mean", "mean"), seeds=("seed", "nunique"), episodes=("size", "sum")).reset_index())


def logs() -> pd.DataFrame:
    """The committed per-task table (columns model, task, paper_dt_ms, success, seeds, episodes)."""
    return pd.read_csv(CSV)


def reference(tasks: tuple[str, ...], dts: tuple[float, ...]) -> tuple[dict[str, dict[float, float]], list[str]]:
    """Their mean success over those of ``tasks`` they logged, per row label and paper Δt in
    ``dts``, and the tasks it is over."""
    table = logs()
    table = table[table.task.isin(tasks) & table.paper_dt_ms.isin(dts)]
    means = table.groupby(["model", "paper_dt_ms"]).success.mean()
    rows = {LABELS[m]: {float(dt): float(means[m, dt]) for dt in dts if (m, dt) in means} for m in FILES}
    return rows, sorted(set(table.task))


def paper_table(final: pd.DataFrame, profile: Profile, any_step: pd.DataFrame | None = None) -> pd.DataFrame:
    """Our success under the authors' stepping at the last step (their metric; ``final``) and at any
    step (``any_step``) beside their logs' means over our tasks and over their nine
    (:func:`reference`), per model and paper Δt."""
    from evaluate.closed_loop.report import PAPER_REFERENCE
    from evaluate.study.profiles import PAPER_TASKS

    dts = tuple(float(d) for d in next(iter(PAPER_REFERENCE.values())))
    mine, _ = reference(profile.tasks, dts)
    nine, _ = reference(PAPER_TASKS, dts)
    present = {v.name for v in profile.variants}
    names = {"baseline": (profile.reference_baseline,), "RK4": (profile.rk4,),
             "Euler": (profile.primary, *([profile.authors] if profile.authors in present else []))}
    ours = tables.success_under(final, "tawm-paper")
    anyw = tables.success_under(any_step if any_step is not None else final.iloc[:0], "tawm-paper")

    def cell(table: pd.DataFrame, variant: str, dt: float):
        found = table[(table.variant == variant) & np.isclose(table.dt_ms.astype(float), dt)] if len(table) else table
        return found.iloc[0] if len(found) else None

    rows = []
    for label in nine:
        variants = next(v for k, v in names.items() if k in label)
        for variant, dt in itertools.product([v for v in variants if v in present or v == profile.primary], dts):
            r, a = cell(ours, variant, dt), cell(anyw, variant, dt)
            rows.append({"model": variant, "paper_dt_ms": dt, "control_period_ms": 10 * dt,
                         "authors_our_tasks": mine[label].get(dt, np.nan), "authors_nine_tasks": nine[label].get(dt, np.nan),
                         "ours": np.nan if r is None else r.value, "ci_low": np.nan if r is None else r.ci_low,
                         "ci_high": np.nan if r is None else r.ci_high, "n": 0 if r is None else int(r.n),
                         "ours_any_step": np.nan if a is None else a.value})
    return pd.DataFrame(rows)
