"""Which of data, recipe, planner or dynamics moves the authors' configuration: each factor is a
pair of variants that differ in it alone (Profile.factors), compared by success at any step under
our stepping over the strata both ran, period by period, by the report's interval rule."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from evaluate.study import answers, tables
from evaluate.study.profiles import Profile


def factor_rows(profile: Profile, episodes: pd.DataFrame) -> pd.DataFrame:
    """Per factor and control period: both variants' success with intervals, and the verdict."""
    cols = ["cause", "factor", "with", "without", "dt_ms", "with_value", "without_value", "verdict", "n_tasks", "n_seeds"]
    if episodes.empty or not profile.factors:
        return pd.DataFrame(columns=cols)
    ep = episodes[(episodes.protocol == "ours") & episodes.final.astype(bool)]
    rows = []
    for cause, factor, a, b in profile.factors:
        both = tables.shared_strata(ep, a, b, ["task", "seed", "eval_seed"])
        if both.empty:
            continue
        ours = tables.best_mode(tables.success(both), lower_is_better=False)
        sa, sb = answers.series(ours, a), answers.series(ours, b)
        for d in sorted(set(sa) & set(sb)):
            rows.append({"cause": cause, "factor": factor, "with": a, "without": b, "dt_ms": d, "with_value": answers.fmt(sa[d]),
                         "without_value": answers.fmt(sb[d]), "verdict": answers.compare(sa[d], sb[d], True),
                         "n_tasks": int(sa[d]["n_tasks"]), "n_seeds": int(sa[d]["n_seeds"])})
    return pd.DataFrame(rows, columns=cols)


def paragraph(rows: pd.DataFrame) -> str | None:
    """One sentence per factor (where it helps, hurts, or changes nothing), then which raise success and
    which lower it, then, per cause, how many of its pairs move success."""
    if rows.empty:
        return None
    pairs = rows.groupby("factor", sort=False).agg(cause=("cause", "first"), way=("verdict", _direction))
    said = []
    for factor, g in rows.groupby("factor", sort=False):
        parts = [f"{k} at {answers.ms(g.dt_ms[g.verdict == k].tolist())}"
                 for k in ("better", "worse", "indistinguishable", "untested") if (g.verdict == k).any()]
        head = g.iloc[0]
        said.append(f"*{factor}* ({head['with']} against {head['without']}, {int(g.n_tasks.max())} task(s) × "
                    f"{int(g.n_seeds.max())} seed(s)): "
                    + "; ".join(parts))
    heads = {"rises": "With it, success rises", "falls": "With it, success falls", "both": "Both ways, by period"}
    close = " ".join(f"{head}: {'; '.join(pairs.index[pairs.way == k])}." for k, head in heads.items()
                     if (pairs.way == k).any()) \
        or "No single change moves success outside its interval at any period run so far."
    counts = [f"{cause} {int(g.way.notna().sum())} of {len(g)}" for cause, g in pairs.groupby("cause", sort=False)]
    return (". ".join(said) + ". " + close + " By cause, pairs that move success of those run: "
            + ", ".join(counts) + ".")


def published(name: str) -> tuple[str, str] | None:
    """The verdict paragraph of profile ``name``'s committed answer (computed from its factors.csv),
    and where that answer is; None where it has not been published."""
    from evaluate.study.profiles import PROFILES

    where = PROFILES[name].published
    path = Path(__file__).resolve().parents[2] / where / "results" / "factors.csv"
    found = paragraph(pd.read_csv(path)) if path.is_file() else None
    return (found, f"{where}/results.md") if found else None


def _direction(verdicts: pd.Series) -> str | None:
    """Which way a pair moves success outside the intervals: rises, falls, both (by period), or None."""
    up, down = (verdicts == "better").any(), (verdicts == "worse").any()
    return "both" if up and down else "rises" if up else "falls" if down else None
