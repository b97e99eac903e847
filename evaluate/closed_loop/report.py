"""Tables, figure and summary of a closed-loop run.

Headline: success at any step (Meta-World's convention); beside it success at the last step and
``success_last_k`` (the fraction of the last k agent steps in success), and the return
normalised per cell (task, protocol, Δt) so that random = 0 and the scripted expert = 1.

Intervals (95 %): success rates by Wilson's score interval on all episodes of all seeds (it stays
informative at 0/n and n/n); return, mean reward and time to success by a percentile bootstrap
that resamples episodes within each seed (strata: checkpoint × evaluation seed), the statistic
being the mean of the seeds' means; plan latency by a bootstrap over agent steps.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

GROUP = ["controller", "kind", "model", "mode", "plan_dt_ms", "task", "protocol", "dt_ms", "paper_dt_ms"]
COLUMNS = [*GROUP, "metric", "value", "ci_low", "ci_high", "n", "n_seeds", "note"]
PAPER_REFERENCE = {
    # The authors' logs: mean success over their nine tasks, their protocol, at the paper's Δt (ms).
    "authors: fixed-Δt baseline": {1: .76, 2.5: .91, 5: .84, 10: .49, 20: .18, 30: .16, 50: .11},
    "authors: time-aware RK4": {1: .85, 2.5: .97, 5: .98, 10: .93, 20: .92, 30: .80, 50: .57},
    "authors: time-aware Euler": {1: .96, 2.5: .97, 5: 1.0, 10: .97, 20: .92, 30: .94, 50: .81},
}


EXPERT_CEILING = 0.9
"""Success (any step) the scripted expert must reach on a cell to count as its ceiling."""


def episode_table(results: list[dict], last_k: int = 10) -> pd.DataFrame:
    """One row per episode of every finished cell (``success_last_k``: NaN for cells recorded
    before success traces were kept)."""
    rows = []
    for r in results:
        c = r["cell"]
        ctrl = c["controller"]
        base = {"controller": _label(ctrl), "kind": ctrl["kind"], "model": ctrl["model"], "mode": ctrl["mode"],
                "plan_dt_ms": np.nan if ctrl["plan_dt"] is None else ctrl["plan_dt"] * 1e3,
                "task": c["task"], "protocol": c["protocol"], "dt_ms": r["control_dt"] * 1e3,
                "paper_dt_ms": c["dt"] * 1e3 if c["protocol"] == "tawm-paper" else np.nan,
                "seed": c["seed"], "checkpoint": c["checkpoint_sha256"][:12], "cell_id": r["cell_id"],
                "latency_ms": float(np.mean(r["latency_s"])) * 1e3, "n_envs": r["n_envs"]}
        rows += [{**base, **{k: v for k, v in ep.items() if k != "success_trace"},
                  "success_last_k": _last_k(ep.get("success_trace"), last_k)} for ep in r["episodes"]]
    df = pd.DataFrame(rows)
    if len(df):
        df["time_to_success_s"] = df["time_to_success_s"].astype(float)
    return df


def _last_k(trace: str | None, k: int) -> float:
    if not trace:
        return float("nan")
    tail = trace[-k:]
    return tail.count("1") / len(tail)


def _label(ctrl: dict) -> str:
    from evaluate.closed_loop.controllers import ControllerSpec

    return ControllerSpec(**ctrl).label


def wilson(k: int, n: int) -> tuple[float, float]:
    ci = stats.binomtest(int(k), int(n)).proportion_ci(0.95, method="wilson")
    return float(ci.low), float(ci.high)


def stratified_mean_ci(strata: list[np.ndarray], seed: int = 0) -> tuple[float, float, float]:
    """Mean of the strata's means and its 95 % percentile bootstrap interval (resampling within
    strata); NaN bounds when there is nothing to resample."""
    strata = [s for s in strata if len(s)]
    if not strata:
        return float("nan"), float("nan"), float("nan")
    value = float(np.mean([s.mean() for s in strata]))
    if min(len(s) for s in strata) < 2:
        return value, float("nan"), float("nan")
    if all(np.ptp(s) == 0 for s in strata):
        return value, value, value
    res = stats.bootstrap(tuple(strata), _mean_of_means, vectorized=True, n_resamples=999, method="percentile",
                          random_state=np.random.default_rng(seed))
    return value, float(res.confidence_interval.low), float(res.confidence_interval.high)


def _mean_of_means(*strata: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean([s.mean(axis=axis) for s in strata], axis=0)


def summarize(episodes: pd.DataFrame, results: list[dict], notes: dict[str, str] | None = None) -> pd.DataFrame:
    """The tidy table: one row per (controller, task, protocol, Δt, metric)."""
    notes = notes or {}
    latency = _latency_by_cell(results)
    rows = []
    for key, g in episodes.groupby(GROUP, dropna=False, sort=True):
        base = dict(zip(GROUP, key, strict=True))
        strata_keys = ["checkpoint", "seed"]
        n_seeds = g.groupby(strata_keys).ngroups
        note = notes.get(base["controller"] + "|" + f"{base['dt_ms']:.6g}", "")
        common = {**base, "n_seeds": n_seeds, "note": note}
        for metric in ("success_any", "success_final"):
            k, n = int(g[metric].sum()), len(g)
            lo, hi = wilson(k, n)
            rows.append({**common, "metric": metric, "value": k / n, "ci_low": lo, "ci_high": hi, "n": n})
        for metric in ("success_last_k", "return", "mean_reward", "time_to_success_s"):
            sub = g.dropna(subset=[metric])
            strata = [s[metric].to_numpy(float) for _, s in sub.groupby(strata_keys)]
            v, lo, hi = stratified_mean_ci(strata)
            rows.append({**common, "metric": metric, "value": v, "ci_low": lo, "ci_high": hi, "n": len(sub)})
        steps = np.concatenate([latency[c] for c in g.cell_id.unique()]) * 1e3
        v, lo, hi = stratified_mean_ci([steps])
        rows.append({**common, "metric": "plan_latency_ms", "value": v, "ci_low": lo, "ci_high": hi, "n": len(steps),
                     "note": f"per batched call for {int(g.n_envs.iloc[0])} environments" + (f"; {note}" if note else "")})
    table = pd.DataFrame(rows, columns=COLUMNS)
    return pd.concat([table, normalised_return(table)], ignore_index=True)


def normalised_return(table: pd.DataFrame) -> pd.DataFrame:
    """(R − R_random) / (R_expert − R_random) per task, protocol and Δt (bounds mapped the same
    way: the references' own uncertainty is not in them); empty without both references."""
    ret = table[table.metric == "return"]
    cell = ["task", "protocol", "dt_ms", "paper_dt_ms"]
    refs = {name: ret[ret.controller == name][cell + ["value"]].rename(columns={"value": name})
            for name in ("random", "expert")}
    if any(r.empty for r in refs.values()):
        return pd.DataFrame(columns=COLUMNS)
    out = ret.merge(refs["random"], on=cell, how="inner").merge(refs["expert"], on=cell, how="inner")
    span = (out.expert - out.random).where(lambda d: d.abs() > 1e-9)
    for col in ("value", "ci_low", "ci_high"):
        out[col] = (out[col] - out.random) / span
    out["metric"] = "return_normalised"
    return out[COLUMNS]


def _latency_by_cell(results: list[dict]) -> dict[str, np.ndarray]:
    return {r["cell_id"]: np.asarray(r["latency_s"], dtype=float) for r in results}


def _x(df: pd.DataFrame) -> pd.Series:
    """The Δt axis of a protocol: the control period (ours) or the paper's Δt (tawm-paper)."""
    return df["paper_dt_ms"].where(df["protocol"] == "tawm-paper", df["dt_ms"])


def weak_expert_cells(table: pd.DataFrame) -> pd.DataFrame:
    """Cells where the scripted expert's success at any step is below ``EXPERT_CEILING``."""
    sel = table[(table.controller == "expert") & (table.metric == "success_any")]
    return sel[sel.value < EXPERT_CEILING]


def markdown_summary(table: pd.DataFrame, settings: str) -> str:
    lines = ["# Closed-loop control across Δt", "", settings, ""]
    for protocol, p in table.groupby("protocol"):
        axis = "the paper's Δt (ms; an agent step is 10·Δt)" if protocol == "tawm-paper" else "control period Δt (ms)"
        lines += [f"## Protocol `{protocol}`: columns are {axis}", ""]
        p = p.assign(x=_x(p))
        weak = weak_expert_cells(p)
        if len(weak):
            lines += [f"**The expert is no ceiling** (success at any step < {EXPERT_CEILING:g}) on: "
                      + "; ".join(f"{r.task} at {r.x:g} ms ({r.value:.2f})" for r in weak.assign(x=_x(weak)).itertuples())
                      + ". Normalised returns there are relative to a weak expert.", ""]
        elif (p.controller == "expert").any():
            lines += [f"The expert reaches success at any step ≥ {EXPERT_CEILING:g} on every cell.", ""]
        for metric, title in (("success_any", "Success at any step (headline)"),
                              ("success_final", "Success at the last step"),
                              ("success_last_k", "Fraction of the last --last-k agent steps in success"),
                              ("return_normalised", "Return normalised per cell: random = 0, expert = 1"),
                              ("return", "Return (sum of rewards over the episode)"),
                              ("plan_latency_ms", "Latency per agent step (ms, all episodes batched)")):
            sel = p[p.metric == metric]
            if not len(sel):
                continue
            wide = sel.pivot_table(index="controller", columns="x", values="value", aggfunc="mean").round(3)
            n = sel.groupby("controller").n.max() if metric in ("success_any", "plan_latency_ms") else None
            lines += [f"### {title} (mean over {sel.task.nunique()} task(s): {', '.join(sorted(sel.task.unique()))})", "",
                      wide.to_markdown(), ""]
            if n is not None and metric == "success_any":
                lines += [f"Episodes per cell: {', '.join(f'{k} {v}' for k, v in n.items())}.", ""]
        if protocol == "tawm-paper":
            ref = pd.DataFrame(PAPER_REFERENCE).T
            lines += ["### For comparison: the authors' logs (nine tasks, 3 seeds × 10 episodes, online training)", "",
                      ref.to_markdown(), ""]
    notes = table[table.note.astype(bool) & (table.metric == "success_final")][["controller", "dt_ms", "note"]]
    if len(notes):
        lines += ["## Notes", "", notes.drop_duplicates().to_markdown(index=False), ""]
    return "\n".join(lines)
