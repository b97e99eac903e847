"""The answers, computed from the aggregated tables (never written by hand), one rule per question
(:data:`RULES`), applied identically to success and to each prediction error.

Two results differ when their 95 % intervals do not overlap; otherwise they are indistinguishable.
A table without the rows a question needs gives ``None`` and the report says what is missing.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import stats

RULES = {
    "q1": "**Yes** when, at the baseline's {ref:g} ms control period, the time-aware model's 95 % interval overlaps "
          "the baseline's or lies on its better side, **and** at no slower control period does it lie wholly on the "
          "worse side. How far the model falls from its own {ref:g} ms figure is reported beside the verdict, not in it.",
    "q2": "At each control period the time-aware model is **better** or **worse** than a baseline where their 95 % "
          "intervals do not overlap, otherwise **indistinguishable**.",
    "q3": "**Yes** when the time-aware model needs more data than the baseline to reach its own plateau: the first "
          "point of its curve whose 95 % interval overlaps that of its best point. Data is counted in training episodes "
          "(the curve over store size) and in updates (the curve over training on the whole store).",
}
"""One rule per question, the same for every metric (the report states them once, at the top)."""
MIN_DISTINCT = 4
"""A rank correlation is printed only for a row with at least this many distinct values."""


def fmt(row) -> str:
    if row is None:
        return "n/a"
    if math.isnan(row["ci_low"]) or math.isnan(row["ci_high"]):
        return f"{row['value']:.3g} (no interval)"
    return f"{row['value']:.3g} [{row['ci_low']:.3g}, {row['ci_high']:.3g}]"


def _has_ci(row) -> bool:
    return not (math.isnan(row["ci_low"]) or math.isnan(row["ci_high"]))


def compare(a, b, higher_is_better: bool) -> str:
    """'better', 'worse' or 'indistinguishable': a against b by their intervals; 'untested' when
    either has none (one sample): a difference of two points is not a result."""
    if not (_has_ci(a) and _has_ci(b)):
        return "untested"
    if a["ci_low"] > b["ci_high"]:
        return "better" if higher_is_better else "worse"
    if a["ci_high"] < b["ci_low"]:
        return "worse" if higher_is_better else "better"
    return "indistinguishable"


def series(df: pd.DataFrame | None, variant: str) -> dict[float, pd.Series]:
    sel = df[df.variant == variant] if df is not None and len(df) else pd.DataFrame()
    return {round(float(r.dt_ms), 6): r for _, r in sel.iterrows()}


def ms(dts) -> str:
    return ", ".join(f"{d:g}" for d in sorted(dts)) + " ms" if len(dts) else "none"


def verdicts(p: dict, b: dict, dts, higher_is_better: bool) -> dict[str, list[float]]:
    """The control periods at which p is better, worse, indistinguishable or untested against b."""
    said = {d: compare(p[d], b[d], higher_is_better) for d in dts}
    return {k: [d for d in dts if said[d] == k] for k in ("better", "worse", "indistinguishable", "untested")}


def q1(table: pd.DataFrame | None, primary: str, baseline: str, ref: float, higher_is_better: bool) -> dict | None:
    """Question 1 by :data:`RULES` for one metric: the verdict and what it rests on."""
    p, b = series(table, primary), series(table, baseline)
    ref = round(ref, 6)
    if ref not in p or ref not in b:
        return None
    slower = sorted(d for d in p if d > ref and d in b)
    out = {"p": p[ref], "b": b[ref], "at_ref": compare(p[ref], b[ref], higher_is_better), "slower": slower,
           "higher_is_better": higher_is_better, "own_rows": p,
           "worse": [d for d in slower if compare(p[d], b[d], higher_is_better) == "worse"],
           "own": [(d, p[d]) for d in sorted(p) if d > ref and _has_ci(p[d]) and _has_ci(p[ref])
                   and (p[d]["ci_high"] < p[ref]["ci_low"] if higher_is_better else p[d]["ci_low"] > p[ref]["ci_high"])]}
    if higher_is_better and all(r["value"] == 0 for s in (p, b) for r in s.values()):
        return {**out, "verdict": "uninformative"}
    if out["at_ref"] == "untested":
        return {**out, "verdict": "untested"}
    yes = out["at_ref"] in ("better", "indistinguishable") and not out["worse"]
    return {**out, "verdict": "yes" if yes else "no"}


def _own(v: dict, ref: float, higher_is_better: bool) -> str:
    """Beside the verdict: the model at its slowest rate against its own reference figure."""
    if not v["slower"]:
        return ""
    d = max(v["slower"])
    r = v["own_rows"][d]
    off = any(x == d for x, _ in v["own"])
    side = ("below" if higher_is_better else "above") if off else "within"
    return f"{fmt(r)} at {d:g} ms, {side} its own {ref:g} ms interval"


def q1_detail(v: dict | None, what: str, primary: str, baseline: str, ref: float) -> str | None:
    """One metric's verdict as a sentence (the question's section lists one per metric)."""
    if v is None:
        return None
    head = {"yes": "Yes", "no": "No", "untested": "Cannot tell", "uninformative": "Not answered"}[v["verdict"]]
    if v["verdict"] == "uninformative":
        return f"{head} by {what}: {primary} and {baseline} are 0 at every control period."
    word = {"better": "better than", "worse": "worse than", "indistinguishable": "indistinguishable from",
            "untested": "not comparable with (no interval)"}[v["at_ref"]]
    slower = (f"worse than it at {ms(v['worse'])}" if v["worse"] else "worse at none") + \
        f" of the slower control periods ({ms(v['slower'])})"
    own = _own(v, ref, v["higher_is_better"])
    return (f"{head} by {what}: at {ref:g} ms, {primary} {fmt(v['p'])} is {word} {baseline} {fmt(v['b'])}; "
            f"{slower}" + (f"; beside the verdict, its own {what}: {own}" if own else "") + ".")


def overall(found: dict[str, dict | None]) -> str | None:
    """'Yes', 'No' or 'Yes by …, no by …' over the metrics that could be decided."""
    decided = {w: v["verdict"] for w, v in found.items() if v is not None and v["verdict"] in ("yes", "no")}
    if not decided:
        return None
    yes = [w for w, x in decided.items() if x == "yes"]
    no = [w for w, x in decided.items() if x == "no"]
    if not no:
        return "Yes" if len(yes) == 1 else "Yes by every measure"
    if not yes:
        return "No" if len(no) == 1 else "No by every measure"
    return f"Yes by {', '.join(yes)}; no by {', '.join(no)}"


def q1_answer(found: dict[str, dict | None], primary: str, baseline: str, ref: float) -> str | None:
    """The first screen's one sentence for question 1 (``found``: metric -> :func:`q1`)."""
    head = overall(found)
    if head is None:
        return None
    here = {w: v for w, v in found.items() if v is not None and v["verdict"] in ("yes", "no")}
    at = "; ".join(f"{w} {fmt(v['p'])} against {fmt(v['b'])}" for w, v in here.items())
    worse = [f"{w} at {ms(v['worse'])}" for w, v in here.items() if v["worse"]]
    slower = sorted({d for v in here.values() for d in v["slower"]})
    tail = f"worse by {'; '.join(worse)}" if worse else f"worse at none of the slower control periods ({ms(slower)})"
    own = [f"{w} {_own(v, ref, v['higher_is_better'])}" for w, v in here.items() if v["slower"]]
    beside = f" Beside the verdict, its own figures: {'; '.join(own)}." if own else ""
    return f"{head}. At {ref:g} ms, {primary} against {baseline}: {at}; it is {tail}.{beside}"


def span(dts: list[float], grid: list[float]) -> str:
    """Control periods as runs of the grid they come from: '1–30 ms', 'every period', 'none'."""
    if not dts:
        return "none"
    if len(dts) == len(grid) and len(grid) > 2:
        return f"every period ({grid[0]:g}–{grid[-1]:g} ms)"
    idx = [grid.index(d) for d in sorted(dts)]
    runs, start = [], idx[0]
    for prev, cur in zip(idx, [*idx[1:], None], strict=True):
        if cur != prev + 1:
            sep = ", " if prev - start == 1 else "–"  # two neighbours read as two
            runs.append(f"{grid[start]:g}" if start == prev else f"{grid[start]:g}{sep}{grid[prev]:g}")
            start = cur
    return ", ".join(runs) + " ms"


def q2(against: dict[str, pd.DataFrame], primary: str, higher_is_better: bool, what: str) -> str | None:
    """Where the time-aware model is better, worse or indistinguishable, against each baseline
    (``against``: baseline -> the table holding both, over the tasks and seeds both have)."""
    parts = []
    for base, table in against.items():
        p, b = series(table, primary), series(table, base)
        common = sorted(set(p) & set(b))
        if common:
            v = verdicts(p, b, common, higher_is_better)
            untested = f", untested at {span(v['untested'], common)}" if v["untested"] else ""
            parts.append(f"against {base} better at {span(v['better'], common)}, worse at {span(v['worse'], common)}, "
                         f"indistinguishable at {span(v['indistinguishable'], common)}{untested}")
    return f"By {what}, {primary} is " + "; ".join(parts) + "." if parts else None


def q2_answer(m: dict, primary: str) -> str | None:
    """One sentence: per baseline, where the primary is better by each measure; where worse, if anywhere."""
    parts, worse = [], []
    for base in next(iter(m.values()))[0]:
        said = []
        for w, (vs, _, hib, _) in m.items():
            pr, ba = series(vs.get(base), primary), series(vs.get(base), base)
            common = sorted(set(pr) & set(ba))
            if common:
                v = verdicts(pr, ba, common, hib)
                said.append(f"by {w} at {span(v['better'], common)}")
                worse += [f"by {w} against {base} at {span(v['worse'], common)}"] if v["worse"] else []
        if said:
            parts.append(f"against {base} better " + ", ".join(said))
    if not parts:
        return None
    return (f"{primary} is " + "; ".join(parts) + "; " + ("worse " + "; ".join(worse) if worse else "worse nowhere")
            + " (elsewhere indistinguishable; the tables under question 1).")



def plateau(curve: pd.DataFrame, higher_is_better: bool):
    """The first x whose interval overlaps that of the curve's best point (x: the index)."""
    best = curve.value.idxmax() if higher_is_better else curve.value.idxmin()
    lo = curve.ci_low.fillna(curve.value)
    hi = curve.ci_high.fillna(curve.value)
    reached = curve.index[(lo <= hi[best]) & (hi >= lo[best])]
    return reached.min(), best


def q3(curves: pd.DataFrame, primary: str, baseline: str, metric: str | None, higher_is_better: bool,
       x: str = "update", model: str = "variant") -> dict | None:
    """The data (``x``: updates or training episodes) each model needs to reach its own plateau."""
    if curves.empty:
        return None
    sel = curves[curves.metric == metric] if metric is not None else curves
    curve = {v: sel[sel[model] == v].set_index(x).sort_index() for v in (primary, baseline)}
    if any(c.index.nunique() < 2 for c in curve.values()):
        return None
    if higher_is_better and all((c.value <= 0).all() for c in curve.values()):
        return {"verdict": "uninformative", "x": x, "baseline": baseline}
    reach = {v: plateau(c, higher_is_better) for v, c in curve.items()}
    return {"verdict": "yes" if reach[primary][0] > reach[baseline][0] else "no", "x": x, "baseline": baseline,
            "reach": {v: int(r) for v, (r, _) in reach.items()},
            "best": {v: curve[v].loc[b] for v, (_, b) in reach.items()}}


UNITS = {"update": "updates", "train_episodes": "training episodes"}


def _reached(v: dict, variant: str) -> str:
    b = v["best"][variant]
    return f"{variant} reaches its plateau ({fmt(b)}) at {v['reach'][variant]:,} {UNITS[v['x']]}"


def q3_detail(v: dict | None, what: str, primary: str, note: str = "") -> str | None:
    if v is None:
        return None
    baseline = v["baseline"]
    if v["verdict"] == "uninformative":
        return f"Not answered by {what}: 0 at every point of {primary} and {baseline}."
    return (f"{'Yes' if v['verdict'] == 'yes' else 'No'} by {what}: {_reached(v, primary)}, "
            f"{_reached(v, baseline)}{note}.")


def q3_answer(found: dict[str, dict | None], primary: str) -> str | None:
    head = overall(found)
    if head is None:
        return None
    here = {w: v for w, v in found.items() if v is not None and v["verdict"] in ("yes", "no")}
    parts = "; ".join(f"by {w}, {v['reach'][primary]:,} {UNITS[v['x']]} against {v['baseline']}'s "
                      f"{v['reach'][v['baseline']]:,}" for w, v in here.items())
    return f"{head} (the data {primary} needs to reach its own plateau): {parts}."


def trend(ours: dict[float, float], theirs: dict[float, float]) -> str:
    """Spearman's rank correlation across paper Δt between our success and the authors', where
    our row takes at least :data:`MIN_DISTINCT` distinct values; otherwise n/a and why."""
    common = sorted(set(ours) & set(theirs))
    a, b = [ours[d] for d in common], [theirs[d] for d in common]
    distinct = len(set(np.round(a, 9)))
    if distinct < MIN_DISTINCT or len(set(b)) < 2:
        return (f"n/a (ours takes {distinct} distinct value(s) over {len(common)} paper Δt; a rank correlation "
                f"needs at least {MIN_DISTINCT})")
    return f"Spearman ρ = {stats.spearmanr(a, b).statistic:.2f} over {len(common)} paper Δt"


def paper_sentence(ours: dict[str, dict[float, float]], theirs: dict[str, dict[float, float]], primary: str,
                   baseline: str) -> str | None:
    """Does our table under the authors' stepping rank paper Δt and models as their logs do?"""
    if not any(ours.values()):
        return None
    parts = [f"{name}: {trend(ours[name], theirs[name])}" for name in theirs if ours.get(name)]
    p, b = ours.get(primary, {}), ours.get(baseline, {})
    common = sorted(set(p) & set(b) & set(theirs.get(primary, {})) & set(theirs.get(baseline, {})))
    if common:
        above = sum(p[d] > b[d] for d in common)
        above_theirs = sum(theirs[primary][d] > theirs[baseline][d] for d in common)
        parts.append(f"{primary} above {baseline} at {above} of {len(common)} paper Δt here, {above_theirs} of "
                     f"{len(common)} in their logs")
    return "Trends against the authors' logs (our tasks): " + "; ".join(parts) + "."
