"""The answer sentences, computed from the aggregated tables (never written by hand).

Two results differ when their 95 % intervals do not overlap; otherwise they are called
indistinguishable. A table without the rows a question needs gives ``None`` and the report says
which cells are missing.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import stats


def fmt(row) -> str:
    if row is None:
        return "n/a"
    if math.isnan(row["ci_low"]) or math.isnan(row["ci_high"]):
        return f"{row['value']:.3g} (no interval: one sample)"
    return f"{row['value']:.3g} [{row['ci_low']:.3g}, {row['ci_high']:.3g}]"


def _bounds(row) -> tuple[float, float]:
    lo, hi = row["ci_low"], row["ci_high"]
    return (row["value"], row["value"]) if math.isnan(lo) or math.isnan(hi) else (lo, hi)


def _has_ci(row) -> bool:
    return not (math.isnan(row["ci_low"]) or math.isnan(row["ci_high"]))


def compare(a, b, higher_is_better: bool) -> str:
    """'better', 'worse' or 'indistinguishable': a against b by their intervals; 'untested' when
    either has none (one sample): a difference of two points is not a result."""
    if not (_has_ci(a) and _has_ci(b)):
        return "untested"
    (alo, ahi), (blo, bhi) = _bounds(a), _bounds(b)
    if alo > bhi:
        return "better" if higher_is_better else "worse"
    if ahi < blo:
        return "worse" if higher_is_better else "better"
    return "indistinguishable"


def _series(df: pd.DataFrame, variant: str) -> dict[float, pd.Series]:
    sel = df[df.variant == variant] if len(df) else df
    return {round(float(r.dt_ms), 6): r for _, r in sel.iterrows()}


def _ms(dts: list[float]) -> str:
    return ", ".join(f"{d:g}" for d in sorted(dts)) + " ms" if dts else "none"


def _over(row) -> str:
    """' on N task(s) × M seed(s)', from an aggregated row's counts (empty when it has none)."""
    if row is None or "n_tasks" not in row or "n_seeds" not in row:
        return ""
    return f" on {int(row['n_tasks'])} task(s) × {int(row['n_seeds'])} seed(s)"


def _all_zero(*series: dict) -> bool:
    values = [r["value"] for s in series for r in s.values()]
    return bool(values) and all(v == 0 for v in values)


def _verdicts(p: dict, b: dict, dts: list[float], higher_is_better: bool) -> dict[str, list[float]]:
    """The Δt at which p is better, worse, indistinguishable or untested against b."""
    verdict = {d: compare(p[d], b[d], higher_is_better) for d in dts}
    return {k: [d for d in dts if verdict[d] == k] for k in ("better", "worse", "indistinguishable", "untested")}


def _said(sel: dict[str, list[float]]) -> str:
    untested = f", with no interval to tell at {_ms(sel['untested'])}" if sel["untested"] else ""
    return (f"better at {_ms(sel['better'])}, worse at {_ms(sel['worse'])} and "
            f"indistinguishable at {_ms(sel['indistinguishable'])}{untested}")


def q1(table: pd.DataFrame, primary: str, baseline: str, dt_ref: float, higher_is_better: bool, what: str) -> str | None:
    """Comparable at the baseline's rate, and no degradation at the slower rates?"""
    p, b = _series(table, primary), _series(table, baseline)
    ref = round(dt_ref, 6)
    if ref not in p or ref not in b:
        return None
    if higher_is_better and _all_zero(p, b):
        return (f"Not answered by {what}: {primary} and {baseline} both have {what} 0 at every Δt, so the "
                "comparison carries no information (models too weak; see issue 13).")
    at_ref = compare(p[ref], b[ref], higher_is_better)
    if at_ref == "untested":
        return (f"Cannot tell ({what}): at the baseline's {dt_ref:g} ms, {primary} has {fmt(p[ref])} against "
                f"{baseline}'s {fmt(b[ref])}, with no intervals to compare.")
    slower = [d for d in p if d > ref]
    worse = [d for d in slower if d in b and compare(p[d], b[d], higher_is_better) == "worse"]
    if higher_is_better:
        # Success should not fall with Δt (the task is the same), so degrading is measured against the
        # model's own 25 ms figure; errors grow with Δt by nature, so there only the baseline is a yardstick.
        # The baseline's verdicts at the slower rates are said either way: a model can degrade and still win.
        degraded = [d for d in slower if _has_ci(p[d]) and _has_ci(p[ref]) and p[d]["ci_high"] < p[ref]["ci_low"]]
        tail = (f"at the slower rates ({_ms(slower)}) it never falls below its {dt_ref:g} ms interval" if not degraded
                else f"it falls below its {dt_ref:g} ms interval at {_ms(degraded)} ("
                     + ", ".join(f"{fmt(p[d])} at {d:g} ms" for d in sorted(degraded)) + ")")
        verdict = _verdicts(p, b, [d for d in slower if d in b], higher_is_better)
        if any(verdict.values()):
            tail += f"; against {baseline} there it is " + _said(verdict)
    else:
        degraded = worse
        tail = (f"at the slower rates ({_ms(slower)}) it is never worse than {baseline}" if not worse
                else f"it is worse than {baseline} at {_ms(worse)}")
    yes = at_ref in ("better", "indistinguishable") and not degraded
    word = {"better": "better than", "worse": "worse than", "indistinguishable": "indistinguishable from"}[at_ref]
    return (f"{'Yes' if yes else 'No'} ({what}): at the baseline's {dt_ref:g} ms, {primary} has {fmt(p[ref])} against "
            f"{baseline}'s {fmt(b[ref])}{_over(p[ref])} ({word} it), and {tail}.")


def q2(against: dict[str, pd.DataFrame], primary: str, higher_is_better: bool, what: str) -> str | None:
    """Where the time-aware model is better, worse or indistinguishable, against each baseline rate
    (``against``: baseline -> the table holding both, over the strata both have)."""
    parts, seen = [], False
    for base, table in against.items():
        p, b = _series(table, primary), _series(table, base)
        seen = seen or bool(p)
        common = sorted(set(p) & set(b))
        if not common:
            continue
        note = " (all 0: uninformative)" if higher_is_better and _all_zero({d: p[d] for d in common}, {d: b[d] for d in common}) else ""
        parts.append(f"against {base}{_over(p[common[0]])} it is {_said(_verdicts(p, b, common, higher_is_better))}{note}")
    if not seen or not parts:
        return None
    return f"By {what}, {primary}: " + "; ".join(parts) + "."


def first_reaching(curve: pd.Series, target: float, higher_is_better: bool) -> int | None:
    hit = curve[curve >= target] if higher_is_better else curve[curve <= target]
    return int(hit.index.min()) if len(hit) else None


def q3(curves: pd.DataFrame, primary: str, baseline: str, metric: str, batch: int, higher_is_better: bool,
       what: str) -> str | None:
    """Updates each model needs to come within 10 % of the best value either reaches."""
    sel = curves[curves.metric == metric] if len(curves) else curves
    series = {v: sel[sel.variant == v].set_index("update").value.sort_index() for v in (primary, baseline)}
    if any(s.index.nunique() < 2 for s in series.values()):
        return None
    best = max(s.max() for s in series.values()) if higher_is_better else min(s.min() for s in series.values())
    if higher_is_better and best <= 0:
        return f"Not answered by {what}: it is 0 at every checkpoint of {primary} and {baseline}."
    target = 0.9 * best if higher_is_better else 1.1 * best
    reach = {v: first_reaching(s, target, higher_is_better) for v, s in series.items()}
    rp, rb = reach[primary], reach[baseline]
    more = rp is None or (rb is not None and rp > rb)
    said = {v: f"after {r} updates ({r * batch:,} sequences)" if r is not None else f"not within {int(series[v].index.max())} updates"
            for v, r in reach.items()}
    return (f"{'Yes' if more else 'No'} ({what}): within 10 % of the best either reaches ({best:.3g}), {primary} "
            f"gets there {said[primary]}, {baseline} {said[baseline]}.")


def trend(ours: dict[float, float], theirs: dict[float, float]) -> str:
    """Spearman's rank correlation across Δt between our success and the authors'."""
    common = sorted(set(ours) & set(theirs))
    if len(common) < 3:
        return f"{len(common)} common Δt: too few for a trend"
    a, b = [ours[d] for d in common], [theirs[d] for d in common]
    if np.ptp(a) == 0 or np.ptp(b) == 0:
        return f"ours is constant ({a[0]:.3g}) across {len(common)} Δt: no ranking to compare"
    rho = stats.spearmanr(a, b).statistic
    # A row of zeros with one success gets a sizeable ρ from where that one success fell: say so.
    distinct = len(set(a))
    ties = f", ours taking only {distinct} distinct values" if distinct < len(common) else ""
    return f"Spearman ρ = {rho:.2f} across {len(common)} Δt{ties}"


def paper_sentence(ours: dict[str, dict[float, float]], theirs: dict[str, dict[float, float]], primary: str,
                   baseline: str) -> str | None:
    """Does our tawm-paper table rank Δt and models as the authors' does?"""
    if not any(ours.values()):
        return None
    parts = [f"{name}: {trend(ours[name], theirs[name])}" for name in theirs if ours.get(name)]
    p, b = ours.get(primary, {}), ours.get(baseline, {})
    common = sorted(set(p) & set(b) & set(theirs[primary]))
    if common:
        above = sum(p[d] > b[d] for d in common)
        above_theirs = sum(theirs[primary][d] > theirs[baseline][d] for d in common)
        parts.append(f"{primary} above {baseline} at {above} of {len(common)} paper Δt here, {above_theirs} of "
                     f"{len(common)} in the authors' logs")
    return "Trends against the authors' logs — " + "; ".join(parts) + "."
