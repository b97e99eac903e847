"""The report of the paper-regime profile (control periods 10-500 ms, ablations of the authors'
configuration), rendered from synthetic, partial tables: what is there is shown, what is not is
said to be missing."""

from __future__ import annotations

import pandas as pd

from evaluate.study import sections, setup
from evaluate.study.authors import paper_table
from evaluate.study.profiles import DEFAULT, PAPER_REGIME
from evaluate.study.report import render

PERIODS = (10.0, 25.0, 50.0, 100.0, 200.0, 300.0, 500.0)


def _rows(values: dict[str, dict[float, float]], half: float = 0.05, **extra) -> pd.DataFrame:
    return pd.DataFrame([{"variant": v, "role": "baseline" if v.startswith("fixed") else "time-aware", "mode": "own",
                          "dt_ms": dt, "value": x, "ci_low": x - half, "ci_high": x + half, "n_seeds": 1, "n_tasks": 3,
                          **extra} for v, by_dt in values.items() for dt, x in by_dt.items()])


SUCCESS = {"tawm-euler": {d: 0.8 for d in PERIODS}, "fixed-25ms": {d: 0.8 if d <= 25 else 0.3 for d in PERIODS},
           "tawm-authors-code": {25.0: 0.1, 100.0: 0.2, 200.0: 0.3, 500.0: 0.4},
           "tawm-authors-code-bc": {25.0: 0.6}}  # partial: one period so far
ERROR = {"tawm-euler": {d: 0.05 for d in PERIODS}, "fixed-25ms": {d: 0.1 for d in PERIODS},
         "tawm-authors-code": {25.0: 0.2}}


def _tables() -> dict:
    success = _rows(SUCCESS, protocol="ours", n=40)
    return {"success": success, "one_step_error": _rows(ERROR), "paper": paper_table(success, PAPER_REGIME),
            "learning_curves": pd.DataFrame(columns=["variant", "metric", "update", "value", "ci_low", "ci_high"]),
            "cells": pd.DataFrame({"cell": ["train/tawm-euler-authors-dynamics/lever-pull-v3/seed0"],
                                   "status": ["not run"], "error": [""]})}


MISSING = {"control": ["closed_loop/ours/lever-pull-v3/fixed-100ms-seed0"], "prediction": [], "curves": [],
           "paper": [], "time_consistency": [], "sizes": []}


def test_the_ablation_table_has_one_row_per_variant_and_says_what_differs():
    t = _tables()
    table = sections.ablation_table(PAPER_REGIME, t["success"], t["one_step_error"]).set_index("variant")
    assert list(table.index) == [v.name for v in setup.ablations(PAPER_REGIME)]
    assert len(table) == 8 and "tawm-euler-tdmpc2-planner" in table.index
    assert table.loc["tawm-authors-code", "success, control period 500 ms"] == "0.4 [0.35, 0.45]"
    assert table.loc["tawm-authors-code-bc", "success, control period 25 ms"] == "0.6 [0.55, 0.65]"
    assert table.loc["tawm-authors-code-bc", "success, control period 100 ms"] == "—"  # not there yet
    differs = table["differs from tawm-authors-code"]
    # Behaviour cloning back, and (as the profile has it) our planner rather than TD-MPC2's: both are said.
    assert differs["tawm-authors-code-bc"].startswith("training without `--learner.bc-coef 0`; planner: MPPI, 2 iterations")
    assert "`--dt.curriculum-updates 200 400`" in differs["tawm-euler-authors-dynamics"]
    assert "trained on the long-holds store" in differs["tawm-authors-code-long-holds"]
    assert differs["tawm-authors-code-our-planner"].startswith("plans with tawm-authors-code's trained model; planner: "
                                                               "MPPI, 2 iterations × 128 samples")
    # The same model as tawm-authors-code: its one-step error is that model's.
    assert table.loc["tawm-authors-code-our-planner", "one-step error, control period 25 ms"] == "0.2 [0.15, 0.25]"
    assert setup.ablations(DEFAULT) == []


def test_a_partial_paper_regime_report_renders_and_says_what_is_missing():
    md = render(PAPER_REGIME, _tables(), MISSING)
    assert "## The authors' configuration, one change at a time" in md
    assert "**Missing**" in md and "1 closed-loop computation(s)" in md
    assert "no closed-loop results yet for fixed-100ms, fixed-25ms-own-store" in md
    # Q1's default rate is still the baseline's 25 ms; the slower rates are 50-500 ms.
    assert "- Yes by success: at 25 ms, tawm-euler 0.8 [0.75, 0.85] is indistinguishable from fixed-25ms" in md
    assert "worse at none of the slower control periods (50, 100, 200, 300, 500 ms)" in md
    assert "against fixed-25ms better by success at 50–500 ms" in md
    assert "## Time-consistency options" not in md  # the profile has none
    assert "RK4" not in md.split("## Beside the authors' logs")[1].split("##")[0].replace("rk4", "")


def test_the_setup_is_read_from_the_profile():
    lines = "\n".join(setup.lines(PAPER_REGIME))
    assert "MPPI, 2 iterations × 128 samples, 16 elites, 8 samples from the policy prior, prior coefficient 300" in lines
    assert "behaviour-cloning weight 100" in lines and "validation seed 1" in lines
    assert "max(100 decisions, 2.5s)" in lines
    assert "10ms, 25ms, 50ms, 100ms, 200ms, 300ms, 500ms" in lines


def _ep(variant: str, protocol: str, rate: float, tts: float, checkpoint: str = "c0", n: int = 10) -> list[dict]:
    return [{"variant": variant, "role": "x", "mode": "time-aware" if variant.startswith("tawm") else "",
             "task": "handle-pull-v3", "protocol": protocol, "dt_ms": 25.0,
             "paper_dt_ms": 2.5 if protocol == "tawm-paper" else float("nan"), "seed": 0, "eval_seed": 2,
             "success_any": float(i < rate * n), "success_final": float(i < rate * n),
             "time_to_success_s": tts if i < rate * n else float("nan"), "sim_s": 2.5, "checkpoint": checkpoint,
             "final": True} for i in range(n)]


def test_two_steppings_at_one_control_period_are_told_apart_by_the_numbers():
    episodes = pd.DataFrame(_ep("tawm-euler", "ours", 0.9, 1.0) + _ep("tawm-euler", "tawm-paper", 0.3, 1.9)
                            + _ep("expert", "ours", 1.0, 0.45, "") + _ep("expert", "tawm-paper", 1.0, 1.15, ""))
    check = sections.protocol_check(episodes, DEFAULT)
    assert len(check) == 4 and check.same_checkpoints.all()
    line = sections.protocol_sentence(check, DEFAULT)
    assert line.startswith("On handle-pull-v3, tawm-euler's success at a 25 ms control period is 0.90 under our "
                           "stepping and 0.30 under the authors' (paper Δt 2.5 ms). Not the metric: at the last step "
                           "they are 0.90 and 0.30.")
    assert "1.00 s against 1.90 s" in line and "even the scripted expert needs 0.45 s against 1.15 s" in line
    assert "2.5 ms there and at the store's h = 0.5 ms under ours" in line and "12.5 ms old" in line
    assert "runs at 2.5 ms under both" in sections.protocol_sentence(check, PAPER_REGIME)
    other = pd.DataFrame(_ep("tawm-euler", "ours", 0.9, 1.0) + _ep("tawm-euler", "tawm-paper", 0.3, 1.9, "c1"))
    assert "The model may differ too: the two steppings' cells planned with different checkpoint files" in \
        sections.protocol_sentence(sections.protocol_check(other, DEFAULT), DEFAULT)
    never = pd.DataFrame(_ep("tawm-euler", "ours", 0.9, 1.0) + _ep("tawm-euler", "tawm-paper", 0.0, 1.9))
    line = sections.protocol_sentence(sections.protocol_check(never, DEFAULT), DEFAULT)
    assert "No episode succeeds under one of them" in line and "nan" not in line


def test_the_curve_over_store_size_pools_the_periods_every_size_ran_at():
    from evaluate.study import tables

    points = sections.size_points(PAPER_REGIME)
    assert points["tawm-euler"] == ("tawm-euler", 150) and points["fixed-25ms-own-store-19ep"] == ("fixed-25ms-own-store", 19)
    rows = []
    for variant, succeed in (("tawm-euler", 1.0), ("tawm-euler-19ep", 0.5)):
        for seed in ((0, 1, 2) if variant == "tawm-euler" else (0, 1)):  # seed 2: the full store only, left out
            for dt in ((25.0, 100.0, 200.0, 500.0) if variant == "tawm-euler" else (25.0, 100.0, 200.0)):
                for e in range(4):
                    ok = 1.0 if dt == 500.0 else float(e < 4 * succeed)  # 500 ms: the full store only, left out
                    rows.append({"variant": variant, "role": "time-aware", "mode": "", "dt_ms": dt, "paper_dt_ms": None,
                                 "protocol": "ours", "final": True, "task": "lever-pull-v3", "seed": seed,
                                 "eval_seed": 2, "update": None, tables.HEADLINE: ok})
    sizes = tables.store_size(pd.DataFrame(rows), points)
    assert list(sizes.train_episodes) == [19, 150] and set(sizes.periods_ms) == {"25 100 200"}
    assert list(sizes.value) == [0.5, 1.0] and list(sizes.n) == [24, 24]
    md = render(PAPER_REGIME, {**_tables(), "store_size": sizes}, MISSING)
    after = md[md.index("against the store's size"):].splitlines()
    row = next(line for line in after if line.startswith("| tawm-euler "))
    small, full = (c.strip() for c in row.split("|")[2:4])
    assert small.startswith("0.5 [") and small != "0.5 [0.5, 0.5]" and full == "1 [1, 1]"  # episodes resampled
    assert "pooled over control periods 25 100 200 ms" in md


def _factor_episodes() -> pd.DataFrame:
    rows = []
    for variant, by_dt in (("tawm-authors-code-bc", {25.0: 0.9, 100.0: 0.5}),
                           ("tawm-authors-code-our-planner", {25.0: 0.1, 100.0: 0.5, 500.0: 0.2})):
        for dt, rate in by_dt.items():
            for e in range(40):
                rows.append({"variant": variant, "role": "time-aware", "mode": "", "dt_ms": dt, "paper_dt_ms": None,
                             "protocol": "ours", "final": True, "task": "lever-pull-v3", "seed": 0, "eval_seed": 2,
                             "update": None, "success_any": float(e < 40 * rate)})
    return pd.DataFrame(rows)


def test_the_verdict_names_the_factors_that_move_success_over_the_strata_both_ran():
    from evaluate.study import verdict

    found = verdict.factor_rows(PAPER_REGIME, _factor_episodes())
    assert set(found.factor) == {"behaviour cloning"} and list(found.dt_ms) == [25.0, 100.0]  # 500 ms: one side only
    assert list(found.verdict) == ["better", "indistinguishable"]
    text = verdict.paragraph(found)
    assert text.startswith("*behaviour cloning* (tawm-authors-code-bc against tawm-authors-code-our-planner, 1 task(s) × 1 seed(s)): "
                           "better at 25 ms; indistinguishable at 100 ms.")
    assert text.endswith("With it, success rises: behaviour cloning. "
                         "By cause, pairs that move success of those run: recipe 1 of 1.")
    falls = verdict.paragraph(found.assign(verdict=["worse", "indistinguishable"]))
    assert "With it, success falls: behaviour cloning. By cause" in falls and "rises" not in falls
    mixed = verdict.paragraph(found.assign(verdict=["worse", "better"]))
    assert "Both ways, by period: behaviour cloning. By cause" in mixed and "rises" not in mixed
    still = verdict.paragraph(found.assign(verdict="indistinguishable"))
    assert "at any period run so far." in still and still.endswith("recipe 0 of 1.")
    untested = verdict.paragraph(found.assign(verdict="untested"))  # no interval: not a result
    assert "untested at 25, 100 ms" in untested and untested.endswith("recipe 0 of 1.")


def test_the_default_report_quotes_the_verdict_of_the_published_paper_regime_answer(tmp_path, monkeypatch):
    import dataclasses

    from evaluate.study import profiles, verdict

    monkeypatch.setitem(profiles.PROFILES, "paper-regime", dataclasses.replace(PAPER_REGIME, published=str(tmp_path)))
    t = {**_tables(), "paper": paper_table(_rows(SUCCESS, protocol="tawm-paper", n=40), DEFAULT)}
    assert "Why the authors' configuration scores" not in render(DEFAULT, t, MISSING)  # nothing published yet
    factors = verdict.factor_rows(PAPER_REGIME, _factor_episodes())
    assert "factors" not in sections.appendix_tables(t) and "factors" in sections.appendix_tables({**t, "factors": factors})
    (tmp_path / "results").mkdir()
    factors.to_csv(tmp_path / "results" / "factors.csv", index=False)
    md = render(DEFAULT, t, MISSING)
    line = next(x for x in md.splitlines() if x.startswith("**Why the authors' configuration scores"))
    assert f"answer, {tmp_path}/results.md, read from its factors.csv" in line
    assert line.endswith("): " + verdict.paragraph(factors))  # the same paragraph after a round trip through CSV
    assert "*behaviour cloning* (tawm-authors-code-bc against tawm-authors-code-our-planner" in line


def test_question_three_reads_the_curve_over_store_size_against_the_own_store_baseline():
    rows = [{"model": m, "train_episodes": n, "periods_ms": "25 100 200", "value": x, "ci_low": x - .05,
             "ci_high": x + .05, "n_seeds": 3, "n_tasks": 3, "n": 180}
            for m, xs in (("tawm-euler", (.5, .8, .8, .8)), ("fixed-25ms-own-store", (.2, .3, .4, .6)))
            for n, x in zip((19, 38, 75, 150), xs, strict=True)]
    md = render(PAPER_REGIME, {**_tables(), "store_size": pd.DataFrame(rows)}, MISSING)
    line = next(x for x in md.splitlines() if x.startswith("- No by success over store size"))
    assert "tawm-euler reaches its plateau (0.8 [0.75, 0.85]) at 38 training episodes" in line
    assert "fixed-25ms-own-store reaches its plateau (0.6 [0.55, 0.65]) at 150 training episodes" in line
    assert "by success over store size, 38 training episodes against fixed-25ms-own-store's 150" in md


def test_the_success_curve_is_read_at_the_period_its_closed_loop_runs():
    from evaluate.study import tables

    assert setup.curve_period_ms(PAPER_REGIME) == 100.0 and setup.curve_period_ms(DEFAULT) == 25.0
    rows = [{"variant": v, "role": "x", "mode": "", "dt_ms": 100.0, "paper_dt_ms": None, "protocol": "ours",
             "final": False, "task": "lever-pull-v3", "seed": 0, "eval_seed": 2, "update": u,
             tables.HEADLINE: float(e < 4 * rate)}
            for v, u, rate in (("tawm-euler", 500, 0.25), ("tawm-euler", 1000, 1.0),
                               ("fixed-25ms", 500, 0.5), ("fixed-25ms", 1000, 0.5)) for e in range(4)]
    curves = tables.learning_curves(pd.DataFrame(), pd.DataFrame(rows), 25.0, 100.0)
    assert curves.set_index(["variant", "update"]).value.to_dict() == {
        ("fixed-25ms", 500): 0.5, ("fixed-25ms", 1000): 0.5, ("tawm-euler", 500): 0.25, ("tawm-euler", 1000): 1.0}
    assert tables.learning_curves(pd.DataFrame(), pd.DataFrame(rows), 25.0, 25.0).empty
    md = render(PAPER_REGIME, {**_tables(), "learning_curves": curves}, MISSING)
    assert "by success at 100 ms over updates: tawm-euler reaches its plateau" in md
