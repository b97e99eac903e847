"""The report's answers are computed from its tables by one rule per question: synthetic tables
in, and when a table changes the sentence changes with it; missing rows say what is missing."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from evaluate.study import answers
from evaluate.study.authors import paper_table
from evaluate.study.profiles import DEFAULT, SMOKE
from evaluate.study.report import render

DTS = (5.0, 25.0, 50.0)


def _rows(values: dict[str, dict[float, float]], half: float = 0.02, **extra) -> pd.DataFrame:
    rows = [{"variant": v, "role": "baseline" if v.startswith("fixed") else "time-aware", "mode": "own", "dt_ms": dt,
             "value": x, "ci_low": x - half, "ci_high": x + half, "n_seeds": 3, "n_tasks": 3, **extra}
            for v, by_dt in values.items() for dt, x in by_dt.items()]
    return pd.DataFrame(rows)


def _tables(success: dict, error: dict, curves: pd.DataFrame | None = None, paper: dict | None = None,
            profile=SMOKE) -> dict:
    ours = _rows(success, protocol="ours", n=90)
    paper_rows = _rows(paper or {}, protocol="tawm-paper", n=90)
    success_table = pd.concat([ours, paper_rows], ignore_index=True)
    return {"one_step_error": _rows(error), "success": success_table,
            "learning_curves": curves if curves is not None else pd.DataFrame(columns=["variant", "metric", "update", "value",
                                                                                       "ci_low", "ci_high", "n_seeds"]),
            "paper": paper_table(success_table, profile), "cells": pd.DataFrame(columns=["cell", "status", "error"])}


NONE_MISSING = {k: [] for k in ("control", "prediction", "curves", "paper", "time_consistency", "sizes")}
FLAT = {"tawm-euler": {5: .8, 25: .8, 50: .8}, "fixed-25ms": {5: .5, 25: .8, 50: .2},
        "fixed-5ms": {5: .8, 25: .3, 50: .1}, "fixed-50ms": {5: .1, 25: .3, 50: .8}}
ERR = {"tawm-euler": {5: 1.0, 25: 1.0, 50: 1.0}, "fixed-25ms": {5: 2.0, 25: 1.0, 50: 0.5},
       "fixed-5ms": {5: 1.0, 25: 2.0, 50: 3.0}, "fixed-50ms": {5: 3.0, 25: 2.0, 50: 1.0}}


def _lines(md: str, start: str) -> list[str]:
    return [ln for ln in md.splitlines() if ln.startswith(start)]


def _answer(md: str, n: int) -> str:
    return [ln for ln in _lines(md, f"{n}. *") if not ln.startswith(f"{n}. **")][0]


def test_one_rule_decides_success_and_error_alike():
    md = render(SMOKE, _tables(FLAT, ERR), NONE_MISSING)
    # Success: indistinguishable at 25 ms, better at 50 ms: yes. Error: indistinguishable at 25 ms, worse at 50 ms: no.
    assert "Yes by success; no by one-step error." in _answer(md, 1)
    assert _lines(md, "- Yes by success: at 25 ms, tawm-euler 0.8 [0.78, 0.82] is indistinguishable from fixed-25ms")
    assert "worse than it at 50 ms of the slower control periods (50 ms)" in _lines(md, "- No by one-step error")[0]
    assert md.count(answers.RULES["q2"]) == 1 and md.count(answers.RULES["q1"].format(ref=25.0)) == 1

    # The same tables with the time-aware model collapsing at 50 ms: every sentence that rests on it changes.
    worse = {**FLAT, "tawm-euler": {5: .8, 25: .8, 50: .1}}
    md2 = render(SMOKE, _tables(worse, ERR), NONE_MISSING)
    assert "No by every measure." in _answer(md2, 1)
    assert "success 0.1 [0.08, 0.12] at 50 ms, below its own 25 ms interval" in _answer(md2, 1)
    assert "against fixed-50ms better at 5, 25 ms, worse at 50 ms" in _lines(md2, "- By success")[0]


def test_falling_from_its_own_figure_is_reported_beside_the_verdict_not_in_it():
    fell = {"tawm-euler": {5: .9, 25: .9, 50: .6}, "fixed-25ms": {5: .5, 25: .5, 50: .3}}
    md = render(SMOKE, _tables(fell, ERR), NONE_MISSING)
    line = _answer(md, 1)
    assert line.split("* ")[1].startswith("Yes by success; no by one-step error.")
    assert "Beside the verdict, its own figures: success 0.6 [0.58, 0.62] at 50 ms, below its own 25 ms interval" in line


def test_missing_rows_name_what_is_missing():
    missing = {**NONE_MISSING, "control": ["closed_loop/ours/tawm-euler/lever-pull-v3/seed0"]}
    md = render(SMOKE, _tables({}, ERR), missing)
    assert "- Not answered by success: 1 computation(s) still missing (`closed_loop/ours/tawm-euler/lever-pull-v3/seed0`)." in md
    assert "**Missing**" in md and "1 closed-loop computation(s)" in md
    assert "- Not answered by success at 25 ms over updates: nothing planned." in md  # no rows, none named
    assert "Not answered: nothing planned." in md  # the answer at the top names no measure
    assert _lines(md, "- No by one-step error")


def test_all_zero_success_is_called_uninformative_and_the_answer_rests_on_the_errors():
    zero = {v: {dt: 0.0 for dt in DTS} for v in FLAT}
    md = render(SMOKE, _tables(zero, ERR), NONE_MISSING)
    assert "- Not answered by success: tawm-euler and fixed-25ms are 0 at every control period." in md
    assert "* No. At 25 ms, tawm-euler against fixed-25ms: one-step error" in _answer(md, 1)


def _curves(reach_p: int, reach_b: int) -> pd.DataFrame:
    rows = []
    for v, reach in (("tawm-euler", reach_p), ("fixed-25ms", reach_b)):
        for u in (1000, 2000, 3000):
            rows.append({"variant": v, "metric": "one_step_error", "update": u, "value": 1.0 if u >= reach else 3.0,
                         "ci_low": np.nan, "ci_high": np.nan, "n_seeds": 3})
    return pd.DataFrame(rows)


def test_question_three_follows_the_learning_curves():
    md = render(SMOKE, _tables(FLAT, ERR, _curves(1000, 2000)), NONE_MISSING)
    line = _lines(md, "- No by one-step error at 25 ms over updates")[0]
    assert ("tawm-euler reaches its plateau (1 (no interval)) at 1,000 updates, fixed-25ms reaches its plateau "
            "(1 (no interval)) at 2,000 updates (8 sequences per update)") in line
    assert "* No (the data tawm-euler needs to reach its own plateau): by one-step error" in _answer(md, 3)
    md = render(SMOKE, _tables(FLAT, ERR, _curves(3000, 1000)), NONE_MISSING)
    assert _lines(md, "- Yes by one-step error at 25 ms over updates") and "* Yes (" in _answer(md, 3)


def test_a_plateau_is_the_first_point_inside_the_best_points_interval():
    from evaluate.study.answers import q3

    def curve(v, xs):
        return [{"model": v, "train_episodes": n, "value": x, "ci_low": x - w, "ci_high": x + w}
                for n, (x, w) in zip((19, 38, 75, 150), xs, strict=True)]

    # the time-aware model wiggles inside its intervals from 38 episodes on; the baseline climbs to 150
    sizes = pd.DataFrame(curve("tawm-euler", [(.2, .05), (.75, .1), (.7, .1), (.8, .1)])
                         + curve("fixed", [(.1, .05), (.3, .05), (.5, .05), (.7, .05)]))
    found = q3(sizes, "tawm-euler", "fixed", None, True, "train_episodes", "model")
    assert found["verdict"] == "no" and found["reach"] == {"tawm-euler": 38, "fixed": 150}
    assert q3(sizes, "fixed", "tawm-euler", None, True, "train_episodes", "model")["verdict"] == "yes"
    zeros = sizes.assign(value=0.0, ci_low=0.0, ci_high=0.0)
    assert q3(zeros, "tawm-euler", "fixed", None, True, "train_episodes", "model")["verdict"] == "uninformative"


def test_the_selected_and_the_last_checkpoint_are_told_apart():
    curves = pd.DataFrame([{"variant": "tawm-euler", "metric": "success_any", "update": u, "value": x, "ci_low": x - .1,
                            "ci_high": x + .1, "n_seeds": 3} for u, x in ((1000, .5), (2000, .9), (3000, .7))])
    md = render(SMOKE, _tables(FLAT, ERR, curves), NONE_MISSING)
    assert ("tawm-euler's success at 25 ms reads 0.8 [0.78, 0.82] at its selected checkpoint (question 1) and "
            "0.7 [0.6, 0.8] at the last checkpoint, update 3,000") in md


def test_every_table_says_control_period_or_paper_dt_in_its_header():
    paper = {"tawm-euler": {1.0: .9, 2.5: .8, 5.0: .7}}
    md = render(SMOKE, _tables(FLAT, ERR, paper=paper), NONE_MISSING)
    lines = md.splitlines()
    headers = [lines[i - 1] for i, ln in enumerate(lines) if re.match(r"^\|[:\-| ]+\|$", ln)]
    assert len(headers) >= 3
    for h in headers:
        assert "control period" in h or "paper Δt" in h, h
    assert "| 1 ms (10 ms) |" in md.replace("   ", " ").replace("  ", " ") or "1 ms (10 ms)" in md


def test_the_authors_row_is_their_mean_over_our_tasks_beside_their_nine():
    from evaluate.closed_loop.report import PAPER_REFERENCE
    from evaluate.study import authors

    t = paper_table(_tables(FLAT, ERR)["success"], DEFAULT)
    euler = t[t.model == "tawm-euler"].set_index("paper_dt_ms")
    logs = authors.logs()
    mine = logs[(logs.model == "Euler") & logs.task.isin(DEFAULT.tasks)].groupby("paper_dt_ms").success.mean()
    assert np.allclose(euler.authors_our_tasks, mine.loc[euler.index])
    # Their nine-task Euler row is the paper's.
    assert np.allclose(euler.authors_nine_tasks.round(2), list(PAPER_REFERENCE["authors: time-aware Euler"].values()))
    assert not np.allclose(euler.authors_our_tasks, euler.authors_nine_tasks)
    md = render(DEFAULT, {**_tables(FLAT, ERR, profile=DEFAULT), "paper": t}, NONE_MISSING)
    assert "their mean over handle-pull-v3, lever-pull-v3, sweep-into-v3 (the row to compare with)" in md
    assert "tested one change at a time (recipe, planner, store, dynamics) in the `paper-regime` profile" in md


def test_a_trend_needs_four_distinct_values():
    theirs = {1.0: .96, 2.5: .97, 5.0: 1.0, 10.0: .97, 20.0: .92, 30.0: .94, 50.0: .81}
    one_success = {dt: (1 / 60 if dt == 5.0 else 0.0) for dt in theirs}
    assert answers.trend(one_success, theirs).startswith("n/a (ours takes 2 distinct value(s) over 7 paper Δt")
    assert answers.trend({dt: dt / 100 for dt in theirs}, theirs) == "Spearman ρ = -0.68 over 7 paper Δt"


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
    v = answers.q1(table, "tawm-euler", "fixed-25ms", 25.0, False)
    assert v["verdict"] == "untested" and answers.overall({"error": v}) is None
    assert answers.q1_detail(v, "error", "tawm-euler", "fixed-25ms", 25.0).startswith("Cannot tell by error")
    assert "untested at 25, 50 ms" in answers.q2({"fixed-25ms": table}, "tawm-euler", False, "error")


def test_spans_of_control_periods_read_as_runs():
    grid = [1.0, 2.5, 5.0, 10.0, 20.0]
    assert answers.span([1.0, 2.5, 5.0], grid) == "1–5 ms"
    assert answers.span([1.0, 5.0, 10.0], grid) == "1, 5, 10 ms"
    assert answers.span([1.0, 5.0, 10.0, 20.0], grid) == "1, 5–20 ms"
    assert answers.span(grid, grid) == "every period (1–20 ms)"
    assert answers.span([], grid) == "none"


def test_success_is_scored_at_any_step_and_the_authors_last_step_metric_sits_beside_their_logs():
    from evaluate.study import tables

    # An expert that reaches the goal and leaves it (lever-pull in Meta-World v3): 1 at any step, 0 at the last.
    episodes = pd.DataFrame([{"variant": "tawm-euler", "role": "time-aware", "mode": "", "dt_ms": 2.5, "paper_dt_ms": 1.0,
                              "protocol": p, "task": "lever-pull-v3", "seed": 0, "eval_seed": 2, "success_any": 1.0,
                              "success_final": 0.0, "final": True} for p in ("ours", "tawm-paper") for _ in range(4)])
    assert set(tables.success(episodes).value) == {1.0}
    t = paper_table(tables.success(episodes, "success_final"), SMOKE, tables.success(episodes))
    row = t[(t.model == "tawm-euler") & np.isclose(t.paper_dt_ms, 1.0)].iloc[0]
    assert row.ours == 0.0 and row.ours_any_step == 1.0 and row.n == 4 and row.control_period_ms == 10.0
    md = render(SMOKE, {**_tables(FLAT, ERR), "paper": t}, NONE_MISSING)
    part = md[md.index("## Beside the authors' logs"):]
    assert "ours, any step" in part and "ours, last step" in part and "*last step* is their metric" in part


def test_no_internal_words_on_the_first_screen():
    md = render(DEFAULT, _tables(FLAT, ERR, profile=DEFAULT), NONE_MISSING)
    first = md[:md.index("## 1.")]
    for word in ("strata", "protocol ours", "issue 1", " cells"):
        assert word not in first, word


def test_the_header_states_when_the_finished_cells_ran_over_every_invocation():
    from evaluate.study.report import _span

    cells = [{"finished": "2026-12-16T20:00:00Z", "wall_s": 3600.0}, {"finished": "2026-12-16T21:30:00Z", "wall_s": 10.0}]
    assert _span(cells) == ", between 2026-12-16 19:00 and 2026-12-16 21:30 UTC (2.50 h wall)"
    assert _span([{"status": "reused"}]) == ""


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
    line = _lines(render(SMOKE, t, NONE_MISSING), "- Yes by success")[0]
    assert "tawm-euler 1 [" in line and "fixed-25ms 0.9 [" in line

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
    curves = tables.learning_curves(pe, pd.DataFrame(), 25.0, 25.0)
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
                      [row("tawm-euler", 500.0, 1, 3.0), row("tawm-euler", 300.0, 1, 2.0)] +  # 500 ms is not 0.25 s
                      [row("tawm-euler", 20.0, 12, 99.0, group="hand"), row("tawm-euler", 20.0, 12, 99.0, metric="frame_skill_cv")])
    got = tables.error_ahead(pe).set_index(["variant", "dt_ms"])
    assert got.horizon_ms.to_dict() == {("tawm-euler", 20.0): 240.0, ("hold", 20.0): 240.0, ("tawm-euler", 50.0): 250.0,
                                        ("tawm-euler", 300.0): 300.0}
    assert got.value.to_dict() == {("tawm-euler", 20.0): 1.2, ("hold", 20.0): 2.4, ("tawm-euler", 50.0): 12.0,
                                   ("tawm-euler", 300.0): 2.0}
    assert set(got["mode"]) == {"own"}

    t = {**_tables(FLAT, ERR), "error_ahead": _rows({"tawm-euler": {5: 1.0, 25: 1.0, 50: 1.0},
                                                     "fixed-25ms": {5: 3.0, 25: 2.0, 50: 3.0}}, horizon_ms=250.0)}
    md = render(SMOKE, t, NONE_MISSING)
    assert "is better than fixed-25ms" in _lines(md, "- Yes by error 0.25 s ahead")[0]
    assert "against fixed-25ms better at every period (5–50 ms)" in _lines(md, "- By error 0.25 s ahead")[0]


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
    assert out.n_seeds == 1 and np.isclose(out.value, 0.3) and out.n_tasks == 3
    assert out.ci_high - out.ci_low < 0.05  # one seed: only its own test episodes' noise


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




def test_publish_copies_the_report_its_figures_and_its_linked_tables(tmp_path):
    from evaluate.study.report import publish

    out = tmp_path / "out"
    (out / "figures").mkdir(parents=True)
    (out / "appendix").mkdir()
    (out / "figures" / "overview.png").write_bytes(b"png")
    (out / "appendix" / "checkpoints.csv").write_text("a\n1\n")
    (out / "report.md").write_text("# T\n\nx\n\n![f](figures/overview.png) [c](appendix/checkpoints.csv)\n")
    text = publish(out, tmp_path / "docs").read_text()
    assert "](results/overview.png)" in text and "](results/checkpoints.csv)" in text and "](appendix/" not in text
    assert sorted(p.name for p in (tmp_path / "docs" / "results").iterdir()) == ["checkpoints.csv", "overview.png"]
