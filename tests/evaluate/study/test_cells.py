"""Cells: identity by stage and arguments, a valid plan for every profile, failures returned."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from evaluate.study.cells import Cell, overridden, plan, run_cell
from evaluate.study.profiles import PROFILES, SMOKE


def test_the_digest_is_the_stage_and_its_arguments_only():
    a = Cell("x", "train", ("--updates", "4"), runtime=("--device", "cpu"))
    assert a.digest == dataclasses.replace(a, name="y", runtime=("--device", "cuda")).digest
    assert a.digest != dataclasses.replace(a, argv=("--updates", "5")).digest
    assert a.digest != dataclasses.replace(a, stage="closed_loop").digest


def test_a_variants_flags_replace_the_profiles_instead_of_repeating_them():
    args = ("--dt-grid", "10ms", "25ms", "--episodes", "20", "--mppi.prior-mean-traj")
    assert overridden(args, ("--dt-grid", "5ms", "--mppi.no-prior-mean-traj")) == (
        "--episodes", "20", "--dt-grid", "5ms", "--mppi.no-prior-mean-traj")
    assert overridden(args, ()) == args
    for profile in PROFILES.values():
        for c in plan(profile, Path("out"), Path("data")):
            if c.stage == "closed_loop":
                flags = [t.replace(".no-", ".") for t in c.argv if t.startswith("--")]
                assert len(flags) == len(set(flags)), (profile.name, c.name)


def test_every_profile_plans_unique_cells_after_their_dependencies():
    for profile in PROFILES.values():
        cells = plan(profile, Path("out"), Path("data"))
        names = [c.name for c in cells]
        assert len(names) == len(set(names))
        seen: set[str] = set()
        for c in cells:
            assert set(c.deps) <= seen, (profile.name, c.name)
            seen.add(c.name)
        trains = [c for c in cells if c.stage == "train"]
        runs = sum(len(v.seeds or profile.seeds) for v in profile.variants if not v.model_from)
        assert len(trains) == len(profile.tasks) * runs


def test_a_variant_that_plans_with_another_ones_model_only_adds_closed_loops_with_its_own_planner():
    profile = PROFILES["paper-regime"]
    cells = plan(profile, Path("out"), Path("data"))
    reuse = [c for c in cells if c.facts.get("variant") == "tawm-euler-tdmpc2-planner"]
    assert reuse and {c.stage for c in reuse} == {"closed_loop"} and {c.facts["seed"] for c in reuse} == {0, 1}
    first = next(c for c in reuse if c.facts["task"] == "lever-pull-v3")
    assert "out/runs/tawm-euler-lever-pull-v3-seed0/checkpoints/best_closed_loop.pt" in first.argv[1]
    assert first.deps == ("train/tawm-euler/lever-pull-v3/seed0", "select/tawm-euler/lever-pull-v3/seed0")
    argv = list(first.argv)
    assert argv[len(argv) - argv[::-1].index("--mppi.num-samples")] == "512"  # its planner's value comes last


def test_a_profile_edit_changes_exactly_the_cells_it_touches():
    before = {c.name: c.digest for c in plan(SMOKE, Path("o"), Path("d"))}
    edited = dataclasses.replace(SMOKE, pe_args=(*SMOKE.pe_args, "--samples", "4"))
    after = {c.name: c.digest for c in plan(edited, Path("o"), Path("d"))}
    changed = {n for n in before if before[n] != after[n]}
    assert changed and all(n.startswith("prediction_error/") and "/update" not in n for n in changed)


def test_a_cell_whose_arguments_do_not_parse_fails_with_the_parsers_message():
    res = run_cell("train", ["--no-such-option", "3"], 0)
    assert not res["ok"] and "no-such-option" in res["error"] + res["log"]
    res = run_cell("prediction_error", ["--store", "/nonexistent.zarr", "--references", "hold"], 0)
    assert not res["ok"] and res["error"].startswith("UserError: store /nonexistent.zarr not found")


def test_mts3_plans_with_its_value_run_or_not_at_all():
    cells = {c.name: c for c in plan(SMOKE, Path("o"), Path("d"))}
    mts3 = cells["closed_loop/ours/mts3/lever-pull-v3/seed0"]
    assert mts3.deps == ("train/mts3/lever-pull-v3/seed0", "train/fixed-25ms/lever-pull-v3/seed0",
                         "select/fixed-25ms/lever-pull-v3/seed0")
    value = mts3.argv[mts3.argv.index("--mts3-value") + 1]
    assert value.endswith("fixed-25ms-lever-pull-v3-seed0/checkpoints/best_closed_loop.pt")
    assert "select/mts3/lever-pull-v3/seed0" not in cells  # MTS3 has no policy prior of its own to select
    alone = dataclasses.replace(SMOKE, variants=tuple(v for v in SMOKE.variants if v.name == "mts3"))
    names = [c.name for c in plan(alone, Path("o"), Path("d"))]
    assert "prediction_error/mts3/lever-pull-v3/seed0" in names and not any("closed_loop/ours/mts3" in n for n in names)


def test_the_answers_use_the_selected_checkpoints_and_the_curves_every_saved_one():
    cells = {c.name: c for c in plan(SMOKE, Path("o"), Path("d"))}
    sel = cells["select/tawm-euler/lever-pull-v3/seed0"]
    assert sel.stage == "select" and sel.argv[:2] == ("--run", str(Path("o/runs/tawm-euler-lever-pull-v3-seed0")))
    for protocol in ("ours", "tawm-paper"):
        cl = cells[f"closed_loop/{protocol}/tawm-euler/lever-pull-v3/seed0"]
        assert cl.deps == ("train/tawm-euler/lever-pull-v3/seed0", sel.name)
        assert cl.argv[1].endswith("checkpoints/best_closed_loop.pt")
        assert cl.facts["final"] and cl.facts["update"] != cl.facts["update"]  # NaN: off the learning curves
    pe = cells["prediction_error/tawm-euler/lever-pull-v3/seed0"]
    assert pe.argv[pe.argv.index("--models") + 1].endswith("checkpoints/best.pt")  # held-out loss picks the predictor
    for update in (2, 4):  # every saved checkpoint, the last included, is a curve point
        for stage in ("prediction_error", "closed_loop/ours"):
            point = cells[f"{stage}/tawm-euler/lever-pull-v3/seed0/update{update}"]
            assert f"update_{update:08d}.pt" in " ".join(point.argv) and not point.facts["final"]
            assert point.facts["update"] == update
    unselected = dataclasses.replace(SMOKE, select_args=())
    names = {c.name: c for c in plan(unselected, Path("o"), Path("d"))}
    assert not any(n.startswith("select/") for n in names)
    assert names["closed_loop/ours/tawm-euler/lever-pull-v3/seed0"].argv[1].endswith("update_00000004.pt")


def test_the_core_comparison_is_planned_for_every_seed_before_the_other_variants():
    profile = PROFILES["default"]
    trains = [c.facts for c in plan(profile, Path("o"), Path("d")) if c.stage == "train"]
    names = [v.name for v in profile.variants]
    order = [(f["variant"] not in profile.first, f["seed"], names.index(f["variant"]), profile.tasks.index(f["task"]))
             for f in trains]
    assert order == sorted(order)
    core = len(profile.seeds) * len(profile.tasks) * 2
    assert {f["variant"] for f in trains[:core]} == {"tawm-euler", "fixed-25ms"} == set(profile.first)
    assert [f["seed"] for f in trains[:core]] == sorted(f["seed"] for f in trains[:core])
    assert trains[0]["variant"] == "tawm-euler" and trains[3]["variant"] == "fixed-25ms"
    assert trains[core]["variant"] == "fixed-5ms" and trains[core]["seed"] == 0


def test_every_training_run_of_the_committed_profiles_gets_the_split_its_trainer_asks_for():
    """Each store a profile records splits as its runs' trainer requires (5 validation episodes,
    every behaviour in every split): checked from the cells' own arguments, recording nothing
    (the default's 40-episode long-hold store once gave 3 and failed every authors run)."""
    from types import SimpleNamespace

    import tyro

    from tawm_data.collect import CollectConfig, parse_mix
    from tawm_data.recording.jobs import assign_behaviours
    from tawm_data.resampling.resample import Dataset
    from tawm_models.config import TrainConfig
    from tawm_models.presets import apply_config

    for profile in (p for p in PROFILES.values() if p is not SMOKE):
        cells = {c.name: c for c in plan(profile, Path("out"), Path("data"))}
        checked = set()
        for c in cells.values():
            if c.stage != "train" or "mts3" in c.argv:
                continue
            collect = next(cells[d] for d in c.deps if cells[d].stage == "collect")
            store = tyro.cli(CollectConfig, args=list(collect.argv))
            train = apply_config(tyro.cli(TrainConfig, args=list(c.argv)))
            kinds = np.asarray(assign_behaviours(store.episodes, parse_mix(store.policy, store.mix), store.seed))
            stand_in = SimpleNamespace(n_episodes=len(kinds), kinds=lambda k=kinds: k, path=collect.out)
            stand_in._check_every_kind = lambda by_kind, f, s=stand_in: Dataset._check_every_kind(s, by_kind, f)
            Dataset.split(stand_in, train.split_fractions, train.split_seed, every_kind=train.every_kind,
                          min_val=train.min_val_episodes)  # raises the trainer's own one-line error
            checked.add(collect.name)
        used = {v.store for v in profile.variants if v.store != "main"}
        assert {f"collect/{t}/{n}" for t in profile.tasks for n in used} <= checked, profile.name  # further stores too


def test_a_variant_scored_on_another_store_reads_its_test_episodes_and_says_so():
    profile = PROFILES["paper-regime"]
    cells = {c.name: c for c in plan(profile, Path("out"), Path("data"))}
    own = cells["prediction_error/fixed-25ms-own-store/lever-pull-v3/seed0"]
    train = cells["train/fixed-25ms-own-store/lever-pull-v3/seed0"]
    assert "data/lever-pull-v3-fixed-25ms.zarr" in train.argv and "collect/lever-pull-v3/fixed-25ms" in train.deps
    assert own.argv[own.argv.index("--store") + 1] == "data/lever-pull-v3.zarr" and "--allow-other-store" in own.argv
    assert "collect/lever-pull-v3" in own.deps
    plain = cells["prediction_error/fixed-25ms/lever-pull-v3/seed0"]
    assert "--allow-other-store" not in plain.argv and plain.deps == ("train/fixed-25ms/lever-pull-v3/seed0",)
