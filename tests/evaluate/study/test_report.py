"""The report's answer sentences are computed from its tables: synthetic tables in, and when a
table changes the sentence changes with it; missing rows say which cells are missing."""

from __future__ import annotations

import numpy as np
import pandas as pd

from evaluate.study import answers
from evaluate.study.profiles import SMOKE
from evaluate.study.report import paper_table, render

DTS = (5.0, 25.0, 50.0)


def _rows(values: dict[str, dict[float, float]], half: float = 0.02, **extra) -> pd.DataFrame:
    rows = [{"variant": v, "role": "baseline" if v.startswith("fixed") else "time-aware", "mode": "own", "dt_ms": dt,
             "value": x, "ci_low": x - half, "ci_high": x + half, "n_seeds": 3, "n_tasks": 3, **extra}
            for v, by_dt in values.items() for dt, x in by_dt.items()]
    return pd.DataFrame(rows)


def _tables(success: dict, error: dict, curves: pd.DataFrame | None = None, paper: dict | None = None) -> dict:
    ours = _rows(success, protocol="ours", n=90)
    paper_rows = _rows(paper or {}, protocol="tawm-paper", n=90)
    success_table = pd.concat([ours, paper_rows], ignore_index=True)
    return {"one_step_error": _rows(error), "success": success_table,
            "learning_curves": curves if curves is not None else pd.DataFrame(columns=["variant", "metric", "update", "value",
                                                                                       "ci_low", "ci_high", "n_seeds"]),
            "paper": paper_table(success_table, SMOKE), "cells": pd.DataFrame(columns=["cell", "status", "error"])}


NONE_MISSING = {k: [] for k in ("control", "prediction", "curves", "paper", "time_consistency")}
FLAT = {"tawm-euler": {5: .8, 25: .8, 50: .8}, "fixed-25ms": {5: .5, 25: .8, 50: .2},
        "fixed-5ms": {5: .8, 25: .3, 50: .1}, "fixed-50ms": {5: .1, 25: .3, 50: .8}}
ERR = {"tawm-euler": {5: 1.0, 25: 1.0, 50: 1.0}, "fixed-25ms": {5: 2.0, 25: 1.0, 50: 0.5},
       "fixed-5ms": {5: 1.0, 25: 2.0, 50: 3.0}, "fixed-50ms": {5: 3.0, 25: 2.0, 50: 1.0}}


def _lines(md: str, start: str) -> list[str]:
    return [ln for ln in md.splitlines() if ln.startswith(start)]


def test_the_answers_follow_the_tables():
    md = render(SMOKE, _tables(FLAT, ERR), NONE_MISSING)
    q1 = [ln for ln in md.splitlines() if ln.startswith("- Yes") or ln.startswith("- No")]
    assert q1[0].startswith("- Yes (success at any step): at the baseline's 25 ms, tawm-euler has 0.8 [0.78, 0.82]")
    assert "indistinguishable from it" in q1[0] and "never falls below its 25 ms interval" in q1[0]
    assert q1[0].endswith("; against fixed-25ms there it is better at 50 ms, worse at none and indistinguishable at none.")
    assert q1[1].startswith("- No (one-step prediction error)") and "worse than fixed-25ms at 50 ms" in q1[1]
    q2 = _lines(md, "- By success at any step")[0]
    assert "against fixed-25ms on 3 task(s) × 3 seed(s) it is better at 5, 50 ms, worse at none and indistinguishable at 25 ms" in q2
    assert "against fixed-5ms on 3 task(s) × 3 seed(s) it is better at 25, 50 ms, worse at none and indistinguishable at 5 ms" in q2

    # The same tables with the time-aware model collapsing at 50 ms: every sentence that rests on it changes.
    worse = {**FLAT, "tawm-euler": {5: .8, 25: .8, 50: .1}}
    md2 = render(SMOKE, _tables(worse, ERR), NONE_MISSING)
    q1b = _lines(md2, "- No (success at any step)")[0]
    assert "falls below its 25 ms interval at 50 ms (0.1 [0.08, 0.12] at 50 ms)" in q1b
    assert "; against fixed-25ms there it is better at none, worse at 50 ms" in q1b  # degraded, and below the baseline
    assert "against fixed-50ms on 3 task(s) × 3 seed(s) it is better at 5, 25 ms, worse at 50 ms" in _lines(md2, "- By success at any step")[0]


def test_missing_rows_name_the_missing_cells():
    missing = {**NONE_MISSING, "control": ["closed_loop/ours/tawm-euler/lever-pull-v3/seed0"]}
    md = render(SMOKE, _tables({}, ERR), missing)
    assert "- Not answered: cells closed_loop/ours/tawm-euler/lever-pull-v3/seed0 missing." in md
    assert "Not answered: cells (none planned) missing." in md  # learning curves: no rows, none named
    assert "- Yes (one-step prediction error)" not in md and "- No (one-step prediction error)" in md


def test_all_zero_success_is_called_uninformative():
    zero = {v: {dt: 0.0 for dt in DTS} for v in FLAT}
    md = render(SMOKE, _tables(zero, ERR), NONE_MISSING)
    assert "Not answered by success at any step: tawm-euler and fixed-25ms both have success at any step 0" in md


def _curves(reach_p: int, reach_b: int) -> pd.DataFrame:
    rows = []
    for v, reach in (("tawm-euler", reach_p), ("fixed-25ms", reach_b)):
        for u in (1000, 2000, 3000):
            rows.append({"variant": v, "metric": "one_step_error", "update": u, "value": 1.0 if u >= reach else 3.0,
                         "ci_low": np.nan, "ci_high": np.nan, "n_seeds": 3})
    return pd.DataFrame(rows)


def test_question_three_follows_the_learning_curves():
    md = render(SMOKE, _tables(FLAT, ERR, _curves(1000, 2000)), NONE_MISSING)
    line = _lines(md, "- No (held-out one-step error at 25 ms)")[0]
    assert "tawm-euler gets there after 1000 updates (8,000 sequences), fixed-25ms after 2000 updates" in line
    md = render(SMOKE, _tables(FLAT, ERR, _curves(3000, 1000)), NONE_MISSING)
    assert _lines(md, "- Yes (held-out one-step error at 25 ms)")


def test_the_authors_table_sits_beside_ours_with_the_trend():
    paper = {"tawm-euler": {1.0: .9, 2.5: .8, 5.0: .7}, "fixed-25ms": {1.0: .5, 2.5: .6, 5.0: .1},
             "tawm-rk4-paper": {1.0: .1, 2.5: .2, 5.0: .3}}
    md = render(SMOKE, _tables(FLAT, ERR, paper=paper), NONE_MISSING)
    line = _lines(md, "- Trends against the authors' logs")[0]
    assert "tawm-euler above fixed-25ms at 3 of 3 paper Δt here, 3 of 3 in the authors' logs" in line
    assert "tawm-rk4-paper: Spearman ρ = 1.00" in line  # .1/.2/.3 rise with the authors' .85/.97/.98
    assert "tawm-euler: Spearman ρ = -1.00" in line  # .9/.8/.7 fall where the authors' .96/.97/1.0 rise
    assert "Meta-World v2 on MuJoCo 2.1" in md and "compare trends and rankings" in md


def test_compare_uses_interval_overlap():
    a = {"value": 0.5, "ci_low": 0.4, "ci_high": 0.6}
    assert answers.compare(a, {"value": 0.2, "ci_low": 0.1, "ci_high": 0.3}, True) == "better"
    assert answers.compare(a, {"value": 0.2, "ci_low": 0.1, "ci_high": 0.3}, False) == "worse"
    assert answers.compare(a, {"value": 0.55, "ci_low": 0.45, "ci_high": 0.65}, True) == "indistinguishable"
    one = {"value": 0.2, "ci_low": float("nan"), "ci_high": float("nan")}
    assert answers.compare(a, one, True) == "untested"  # two points are not a difference


def test_without_intervals_the_answer_is_cannot_tell():
    table = _rows({"tawm-euler": {25: 1.0, 50: 1.0}, "fixed-25ms": {25: 3.0, 50: 3.0}}).assign(
        ci_low=float("nan"), ci_high=float("nan"))
    line = answers.q1(table, "tawm-euler", "fixed-25ms", 25.0, False, "error")
    assert line.startswith("Cannot tell (error)") and line.endswith("with no intervals to compare.")
    assert "with no interval to tell at 25, 50 ms" in answers.q2({"fixed-25ms": table}, "tawm-euler", False, "error")


def test_success_is_scored_at_any_step_and_the_authors_last_step_metric_sits_beside_their_logs():
    from evaluate.study import tables

    # An expert that reaches the goal and leaves it (lever-pull in Meta-World v3): 1 at any step, 0 at the last.
    episodes = pd.DataFrame([{"variant": "tawm-euler", "role": "time-aware", "mode": "", "dt_ms": 2.5, "paper_dt_ms": 1.0,
                              "protocol": p, "task": "lever-pull-v3", "seed": 0, "eval_seed": 2, "success_any": 1.0,
                              "success_final": 0.0, "final": True} for p in ("ours", "tawm-paper") for _ in range(4)])
    assert set(tables.success(episodes).value) == {1.0}
    t = paper_table(tables.success(episodes, "success_final"), SMOKE, tables.success(episodes))
    row = t[(t.model == "tawm-euler") & np.isclose(t.paper_dt_ms, 1.0)].iloc[0]
    assert row.ours == 0.0 and row.ours_any_step == 1.0 and row.n == 4
    md = render(SMOKE, {**_tables(FLAT, ERR), "paper": t}, NONE_MISSING)
    paper_part = md[md.index("## Beside the authors' logs"):]
    assert "ours_any_step" in paper_part and "their metric (success at the last step)" in paper_part


def test_the_authors_configuration_stands_beside_their_euler_row_and_gets_its_own_trend():
    from evaluate.study import tables

    # Ours falls with Δt as theirs does (their Euler row dips at 20 ms): a positive rank correlation.
    rates = {1.0: 0.9, 2.5: 0.8, 5.0: 1.0, 10.0: 0.7, 20.0: 0.2, 30.0: 0.3, 50.0: 0.1}
    episodes = pd.DataFrame([{"variant": "tawm-authors", "role": "time-aware", "mode": "", "dt_ms": dt * 10,
                              "paper_dt_ms": dt, "protocol": "tawm-paper", "task": "lever-pull-v3", "seed": 0,
                              "eval_seed": 2, "success_any": float(i < 10 * r), "success_final": float(i < 10 * r),
                              "final": True} for dt, r in rates.items() for i in range(10)])
    t = paper_table(tables.success(episodes, "success_final"), SMOKE, tables.success(episodes))
    mine = t[t.model == "tawm-authors"].set_index("paper_dt_ms")
    assert mine.authors.to_dict() == {1: .96, 2.5: .97, 5: 1.0, 10: .97, 20: .92, 30: .94, 50: .81}
    assert np.allclose(mine.ours.to_numpy(), list(rates.values()))
    # The primary keeps its own rows beside the same logs, empty here.
    assert t[t.model == "tawm-euler"].ours.isna().all() and len(t[t.model == "tawm-euler"]) == 7
    md = render(SMOKE, {**_tables(FLAT, ERR), "paper": t}, NONE_MISSING)
    part = md[md.index("## Beside the authors' logs"):]
    assert "tawm-authors: Spearman ρ = 0.88 across 7 Δt" in part and "stands beside tawm-authors" in part


def test_the_header_states_when_the_finished_cells_ran_over_every_invocation():
    from evaluate.study.report import _span

    cells = [{"finished": "2026-12-16T20:00:00Z", "wall_s": 3600.0}, {"finished": "2026-12-16T21:30:00Z", "wall_s": 10.0}]
    assert _span(cells) == ", between 2026-12-16 19:00 and 2026-12-16 21:30 UTC (2.50 h wall)"
    assert _span([{"status": "reused"}]) == ""


def test_rows_over_fewer_tasks_are_named():
    short = {**FLAT}
    t = _tables(short, ERR)
    t["success"].loc[t["success"].variant == "fixed-50ms", "n_tasks"] = 2
    md = render(SMOKE, t, NONE_MISSING)
    assert "Partial rows: tawm-euler's success covers 3 task(s), these fewer (fixed-50ms 2)" in md
    assert "Partial rows" not in render(SMOKE, _tables(FLAT, ERR), NONE_MISSING)


def _episodes(success_by: dict[tuple[str, str], float], n: int = 10) -> pd.DataFrame:
    """Closed-loop episodes at 25 ms: ``n`` per (variant, task), the first round(n * rate) successful."""
    rows = [{"variant": v, "role": "baseline" if v.startswith("fixed") else "time-aware", "mode": "", "dt_ms": 25.0,
             "paper_dt_ms": np.nan, "protocol": "ours", "task": task, "seed": 0, "eval_seed": 2,
             "success_any": float(i < round(n * rate)), "success_final": 0.0, "final": True}
            for (v, task), rate in success_by.items() for i in range(n)]
    return pd.DataFrame(rows)


def test_comparisons_use_only_the_tasks_both_models_ran():
    from evaluate.study import tables

    # tawm-euler on two tasks (easy 1.0, hard 0.0), fixed-25ms on the easy one only (0.9): pooled, tawm's
    # 0.5 is below fixed's 0.9; on the task both ran, tawm's 1.0 is not.
    ep = _episodes({("tawm-euler", "easy"): 1.0, ("tawm-euler", "hard"): 0.0, ("fixed-25ms", "easy"): 0.9}, n=40)
    pooled = tables.success(ep)
    assert pooled.set_index("variant").value.to_dict() == {"fixed-25ms": 0.9, "tawm-euler": 0.5}
    pair = tables.paired_success(ep, "tawm-euler", ["fixed-25ms", "fixed-5ms"])
    assert set(pair.against) == {"fixed-25ms"}  # fixed-5ms has no episodes: no pair
    assert pair.set_index("variant").value.to_dict() == {"fixed-25ms": 0.9, "tawm-euler": 1.0}
    assert set(pair.n_tasks) == {1}
    t = {**_tables(FLAT, ERR), "success": pooled, "success_paired": pair}
    line = _lines(render(SMOKE, t, NONE_MISSING), "- Yes (success at any step)")[0]
    assert "tawm-euler has 1 [" in line and "against fixed-25ms's 0.9 [" in line and "on 1 task(s) × 1 seed(s)" in line

    err = pd.DataFrame([{"variant": v, "role": "x", "mode": "own", "dt_ms": 25.0, "task": task, "seed": seed,
                         "update": 1, "value": x, "ci_low": np.nan, "ci_high": np.nan}
                        for v, task, seed, x in [("tawm-euler", "easy", 0, 1.0), ("tawm-euler", "hard", 0, 5.0),
                                                 ("tawm-euler", "easy", 1, 1.0), ("fixed-25ms", "easy", 0, 2.0)]])
    pe = tables.paired_error(err, "tawm-euler", ["fixed-25ms"]).set_index("variant")
    assert pe.value.to_dict() == {"fixed-25ms": 2.0, "tawm-euler": 1.0} and set(pe.n_seeds) == {1}


def test_learning_curves_compare_each_checkpoint_over_the_tasks_every_curve_variant_has():
    from evaluate.study import tables

    pe = pd.DataFrame([{"metric": "frame_rmse", "group": "overall", "horizon": 1, "final": False, "variant": v,
                        "role": "x", "mode": "own", "dt_ms": 25.0, "task": task, "seed": 0, "update": u, "value": x,
                        "ci_low": np.nan, "ci_high": np.nan}
                       for v, task, u, x in [("tawm-euler", "easy", 500, 1.0), ("tawm-euler", "hard", 500, 9.0),
                                             ("tawm-euler", "easy", 1000, 1.0), ("tawm-euler", "hard", 1000, 9.0),
                                             ("fixed-25ms", "easy", 500, 2.0), ("fixed-25ms", "easy", 1000, 2.0)]])
    curves = tables.learning_curves(pe, pd.DataFrame(), 25.0)
    assert curves.groupby("variant").value.max().to_dict() == {"fixed-25ms": 2.0, "tawm-euler": 1.0}


def test_the_error_a_quarter_second_ahead_reads_every_model_at_one_shared_horizon():
    from evaluate.study import tables

    def row(variant, dt, horizon, value, group="overall", metric="frame_rmse"):
        return {"variant": variant, "role": "x", "mode": "", "task": "t", "seed": 0, "update": np.nan, "final": True,
                "dt_ms": dt, "horizon": horizon, "horizon_ms": horizon * dt, "metric": metric, "group": group,
                "value": value, "ci_low": value - .01, "ci_high": value + .01}

    pe = pd.DataFrame([row("tawm-euler", 20.0, h, h / 10) for h in (1, 5, 12, 20)] +
                      [row("hold", 20.0, h, h / 5) for h in (1, 12, 13)] +  # 13 steps: not every model has it
                      [row("tawm-euler", 50.0, h, 7.0 + h) for h in (1, 5)] +
                      [row("tawm-euler", 20.0, 12, 99.0, group="hand"), row("tawm-euler", 20.0, 12, 99.0, metric="frame_skill_cv")])
    got = tables.error_ahead(pe).set_index(["variant", "dt_ms"])
    assert got.horizon_ms.to_dict() == {("tawm-euler", 20.0): 240.0, ("hold", 20.0): 240.0, ("tawm-euler", 50.0): 250.0}
    assert got.value.to_dict() == {("tawm-euler", 20.0): 1.2, ("hold", 20.0): 2.4, ("tawm-euler", 50.0): 12.0}
    assert set(got["mode"]) == {"own"}

    t = {**_tables(FLAT, ERR), "error_ahead": _rows({"tawm-euler": {5: 1.0, 25: 1.0, 50: 1.0},
                                                     "fixed-25ms": {5: 3.0, 25: 2.0, 50: 3.0}}, horizon_ms=250.0)}
    md = render(SMOKE, t, NONE_MISSING)
    assert _lines(md, "- Yes (frame error 0.25 s ahead)")[0].count("better than it") == 1
    assert "against fixed-25ms on 3 task(s) × 3 seed(s) it is better at 5, 25, 50 ms" in _lines(md, "- By frame error 0.25 s ahead")[0]
    assert "### Held-out frame error 0.25 s ahead" in md


def test_a_seed_that_covers_fewer_tasks_is_left_out_of_the_interval():
    from evaluate.study import tables

    def row(task, seed, value):
        return {"variant": "fixed-50ms", "role": "baseline", "mode": "own", "dt_ms": 25.0, "task": task, "seed": seed,
                "value": value, "ci_low": value - 0.01, "ci_high": value + 0.01}

    full = [row(t, s, v + s / 100) for s in (0, 1) for t, v in (("a", 0.1), ("b", 0.2), ("c", 0.6))]
    out = tables.over_seeds(pd.DataFrame(full)).iloc[0]
    assert out.n_seeds == 2 and np.isclose(out.value, 0.305) and out.ci_low < out.value < out.ci_high
    # Seed 1 on task a only (a partial study): its 0.11 is not a seed's draw of the three-task mean.
    out = tables.over_seeds(pd.DataFrame(full[:4])).iloc[0]
    assert out.n_seeds == 1 and np.isclose(out.value, 0.3) and np.isnan(out.ci_low) and out.n_tasks == 3


def test_success_pools_only_the_seeds_that_cover_every_task():
    from evaluate.study import tables

    # Seed 0 on both tasks (easy 1.0, hard 0.0), seed 1 on the easy one only: counting seed 1 would weigh
    # the easy task twice (0.667) and call the mean two seeds'.
    seed0 = _episodes({("tawm-euler-discount-per-step", "easy"): 1.0, ("tawm-euler-discount-per-step", "hard"): 0.0})
    seed1 = _episodes({("tawm-euler-discount-per-step", "easy"): 1.0}).assign(seed=1)
    out = tables.success(pd.concat([seed0, seed1], ignore_index=True)).iloc[0]
    assert out.value == 0.5 and out.n_seeds == 1 and out.n_tasks == 2 and out.n == 20
    # Once seed 1 covers both tasks it counts.
    seed1 = _episodes({("tawm-euler-discount-per-step", "easy"): 1.0, ("tawm-euler-discount-per-step", "hard"): 0.5}).assign(seed=1)
    out = tables.success(pd.concat([seed0, seed1], ignore_index=True)).iloc[0]
    assert out.value == 0.625 and out.n_seeds == 2 and out.n == 40


def test_a_fixed_model_at_a_tie_between_its_modes_is_shown_direct_whatever_the_row_order():
    from evaluate.study.tables import best_mode

    rows = pd.DataFrame([{"variant": "fixed-25ms", "mode": m, "dt_ms": 25.0, "value": 0.5} for m in ("direct", "adjusted")]
                        + [{"variant": "fixed-25ms", "mode": "adjusted", "dt_ms": 50.0, "value": 0.7},
                           {"variant": "fixed-25ms", "mode": "direct", "dt_ms": 50.0, "value": 0.6}])
    for order in (rows, rows.iloc[::-1], rows.sample(frac=1.0, random_state=3)):
        best = best_mode(order, lower_is_better=False).set_index("dt_ms")
        assert best.loc[25.0, "mode"] == "direct" and best.loc[50.0, "mode"] == "adjusted"


def test_a_trend_resting_on_ties_says_how_few_values_ours_takes():
    theirs = {1.0: .96, 2.5: .97, 5.0: 1.0, 10.0: .97, 20.0: .92, 30.0: .94, 50.0: .81}
    one_success = {dt: (1 / 60 if dt == 5.0 else 0.0) for dt in theirs}
    line = answers.trend(one_success, theirs)
    assert line.startswith("Spearman ρ = 0.62 across 7 Δt") and line.endswith("ours taking only 2 distinct values")
    assert answers.trend({dt: dt / 100 for dt in theirs}, theirs) == "Spearman ρ = -0.68 across 7 Δt"  # no ties: nothing added
