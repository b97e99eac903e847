"""Does the spectrum predict the collapse? Each store's recommended Δt_max (evaluate.spectral)
beside the control period at which a fixed-Δt baseline's success first falls below its own."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from evaluate.closed_loop.report import wilson
from evaluate.study.cells import FINISHED, Cell
from evaluate.study.profiles import Profile


def spectral_rows(cells: list[Cell], status: dict[str, dict]) -> pd.DataFrame:
    """Per task, Δt_max of its first power fraction over all episodes, from velocity and from position spectra."""
    rows = []
    for c in cells:
        path = Path(c.out) / "summary.parquet"  # the record keeps parquet tables, not csv
        if c.stage != "spectral" or status[c.name]["status"] not in FINISHED or not path.exists():
            continue
        df = pd.read_parquet(path)
        df = df[(df.behaviour == "all") & (df.fraction == df.fraction.max())]
        row = {"task": c.facts["task"], "fraction": float(df.fraction.max())}
        for basis, part in df.groupby("basis"):
            first = part.iloc[0]
            row.update({f"dt_max_{basis}_ms": first.dt_max_ms, f"ci_low_{basis}_ms": first.dt_max_ci_low_ms,
                        f"ci_high_{basis}_ms": first.dt_max_ci_high_ms})
        rows.append(row)
    return pd.DataFrame(rows)


def first_fall(episodes: pd.DataFrame, variant: str, task: str, own_ms: float) -> float | None:
    """The shortest control period above ``own_ms`` where ``variant``'s success on ``task`` in its
    better mode (every training seed pooled, Wilson 95 %) lies wholly below its interval at
    ``own_ms``; NaN: none within the grid; None: its own period has not run."""
    ep = episodes[(episodes.variant == variant) & (episodes.task == task) & (episodes.protocol == "ours")] \
        if len(episodes) else episodes
    if not len(ep) or not (ep.dt_ms == own_ms).any():
        return None
    modes = ep.assign(mode=ep["mode"].fillna("")).groupby(["dt_ms", "mode"]).success_any.agg(["sum", "count", "mean"])
    by = modes.sort_values("mean").groupby(level="dt_ms").tail(1).droplevel("mode").sort_index()  # its better mode
    floor = wilson(int(by.loc[own_ms, "sum"]), int(by.loc[own_ms, "count"]))[0]
    for dt, r in by[by.index > own_ms].iterrows():
        if wilson(int(r["sum"]), int(r["count"]))[1] < floor:
            return float(dt)
    return float("nan")


def sentence(task: str, spec: pd.Series | None, fall: float | None, baseline: str, own_ms: float) -> str:
    if spec is None:
        return f"{task}: no spectrum yet."
    said = (f"{task}: the spectrum recommends Δt_max = {spec.dt_max_velocity_ms:.3g} ms "
            f"[{spec.ci_low_velocity_ms:.3g}, {spec.ci_high_velocity_ms:.3g}] from velocities, "
            f"{spec.dt_max_position_ms:.3g} ms from positions")
    if fall is None:
        return f"{said}; {baseline} has not run at its own {own_ms:g} ms yet."
    if np.isnan(fall):
        return f"{said}; {baseline}'s success falls below its own {own_ms:g} ms interval at no longer period of the grid."
    where = ("beyond both" if fall > spec.dt_max_position_ms else "between the two" if fall > spec.dt_max_velocity_ms
             else "within the velocity spectrum's Δt_max")
    return f"{said}; {baseline}'s success first falls below its own {own_ms:g} ms interval at {fall:g} ms, {where}."


def section(profile: Profile, spectral: pd.DataFrame, episodes: pd.DataFrame) -> list[str]:
    """The report's section, empty for a profile without spectral cells."""
    if not profile.spectral_args:
        return []
    baseline, own = profile.reference_baseline, profile.reference_dt_ms
    by_task = {r.task: r for r in spectral.itertuples()} if len(spectral) else {}
    lines = ["## Does the spectrum predict the collapse?", "",
             f"Δt_max = 1 / (2 f_max), f_max holding {spectral.fraction.max() if len(spectral) else 0.99:g} of the "
             f"store's spectral power (`python -m evaluate.spectral` on each task's store; 95 % intervals over "
             f"episodes), beside the control period at which {baseline} first does worse than at its own "
             f"{own:g} ms (success at any step, every training seed pooled, Wilson 95 % intervals).", ""]
    lines += [f"- {sentence(t, by_task.get(t), first_fall(episodes, baseline, t, own), baseline, own)}"
              for t in profile.tasks]
    return [*lines, ""]
