"""A study's record (``--publish`` writes it, ``--restore`` reads it): a fresh clone continues the
committed study, reporting the same tables, and recomputes a left-out checkpoint or store only
when a cell still to run needs it — with the same result as the first time."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from evaluate.study import runner
from evaluate.study.cells import marker_file, plan
from evaluate.study.config import StudyConfig
from evaluate.study.profiles import DEFAULT, SMOKE
from evaluate.study.record import _unpack, kept_values, reproduced, write_record
from evaluate.study.sections import recomputed_line
from tawm_data.common.errors import UserError

NEEDED = "closed_loop/ours/tawm-euler/lever-pull-v3/seed0"


def _profile():
    variants = tuple(v for v in SMOKE.variants if v.name == "tawm-euler")
    return dataclasses.replace(SMOKE, variants=variants, collect_args=("--episodes", "4", "--physics-dt", "2.5ms"))


@pytest.fixture(scope="module")
def published(tmp_path_factory):
    root = tmp_path_factory.mktemp("record")
    cfg = StudyConfig(profile="smoke", out=root / "out", data=root / "data", device="cpu", progress=False,
                      publish=root / "docs")
    res = runner.run(cfg, _profile())
    assert {s["status"] for s in res["status"].values()} == {"done"}
    keep = root / "first"
    shutil.copytree(cfg.out_path(), keep)
    return cfg, res, keep


def _fresh_clone(cfg: StudyConfig) -> None:
    shutil.rmtree(cfg.out_path())
    shutil.rmtree(cfg.data_path(), ignore_errors=True)


def _ran(monkeypatch) -> list[str]:
    calls: list[str] = []
    real = runner.run_cell

    def spy(stage, args, threads):
        calls.append(args[args.index("--out") + 1] if "--out" in args else args[args.index("--run") + 1])
        return real(stage, args, threads)

    monkeypatch.setattr(runner, "run_cell", spy)
    return calls


def test_the_record_has_every_finished_cell_and_no_checkpoint_or_store(published):
    cfg, res, _ = published
    record = res["record"]
    manifest = json.loads((record / "record.json").read_text())
    assert set(manifest["cells"]) == set(res["status"])
    packed = {**_unpack(record, markers=True), **_unpack(record, markers=False)}
    assert not [n for n in packed if n.endswith(".pt") or ".zarr" in n]
    assert "files/runs/tawm-euler-lever-pull-v3-seed0/metrics.csv" in packed
    assert {p.name for p in record.iterdir()} == {"record.json", "cells.tar.xz", *(f"{d}.tar.xz" for d in
                                                  {n.split("/")[1] for n in packed if n.startswith("files/")})}
    again = record.with_name("again")
    write_record(cfg.out_path(), cfg.data_path(), _profile(), plan(_profile(), cfg.out_path(), cfg.data_path()),
                 res["status"], again)
    assert all((record / p.name).read_bytes() == p.read_bytes() for p in again.iterdir())  # the same bytes
    train = manifest["cells"]["train/tawm-euler/lever-pull-v3/seed0"]
    assert any(p.endswith(".pt") for p in train["left_out"]) and "config.json" in " ".join(train["kept"])
    assert manifest["cells"]["collect/lever-pull-v3"]["left_out"] == [str(cfg.data_path() / "lever-pull-v3.zarr")]


def test_a_fresh_clone_restores_the_study_runs_nothing_and_reports_the_same(published, monkeypatch):
    cfg, res, first = published
    _fresh_clone(cfg)
    calls = _ran(monkeypatch)
    again = runner.run(dataclasses.replace(cfg, publish=cfg.publish.with_name("docs-again"), restore=res["record"]),
                       _profile())
    assert again["executed"] == 0 and calls == []
    # Published again, the restored cells keep what the first record left out (the next clone
    # must know the checkpoints are missing).
    manifests = [json.loads((r / "record.json").read_text())["cells"] for r in (res["record"], again["record"])]
    assert manifests[0] == manifests[1]
    assert {s["status"] for s in again["status"].values()} == {"reused"}
    for table in ("success", "one_step_error", "learning_curves", "selection", "validation"):
        pd.testing.assert_frame_equal(pd.read_parquet(cfg.out_path() / "tables" / f"{table}.parquet"),
                                      pd.read_parquet(first / "tables" / f"{table}.parquet"))
    assert not cfg.data_path().exists()  # no store recorded: no cell needed one


@pytest.mark.parametrize("needed, where", [
    (NEEDED, "closed_loop/ours/lever-pull-v3/tawm-euler-seed0"),
    # A curve point needs only the training run, but retraining replaces the run's folder, so the
    # selection inside it is made again too.
    (NEEDED + "/update2", "curves/closed_loop/ours/lever-pull-v3/tawm-euler-seed0-update2"),
])
def test_a_cell_still_to_run_recomputes_exactly_the_left_out_inputs_it_needs(published, monkeypatch, needed, where):
    cfg, res, first = published
    _fresh_clone(cfg)
    runner.run(dataclasses.replace(cfg, publish=None, restore=res["record"]), _profile())
    (cfg.out_path() / "cells" / marker_file(needed)).unlink()
    calls = _ran(monkeypatch)
    again = runner.run(dataclasses.replace(cfg, publish=None), _profile())
    run = "runs/tawm-euler-lever-pull-v3-seed0"
    out = cfg.out_path()
    assert sorted(calls) == sorted([str(cfg.data_path() / "lever-pull-v3.zarr"), str(out / run), str(out / run),
                                    str(out / where)])
    assert again["executed"] == 4
    for name in ("train/tawm-euler/lever-pull-v3/seed0", "select/tawm-euler/lever-pull-v3/seed0"):
        assert again["status"][name]["reproduced"] is True  # checked, not assumed
    # A checkpoint's hash covers its provenance (when it was written), so it names the new file;
    # latency is wall time.
    episodes = [pd.read_parquet(root / where / "episodes.parquet").drop(columns=["checkpoint", "cell_id", "latency_ms"])
                for root in (out, first)]
    pd.testing.assert_frame_equal(*episodes)
    metrics = [pd.read_csv(root / run / "metrics.csv").drop(columns="wall_s") for root in (out, first)]
    pd.testing.assert_frame_equal(*metrics)
    for table in ("selection", "success", "validation"):
        pd.testing.assert_frame_equal(*[pd.read_parquet(root / "tables" / f"{table}.parquet").drop(columns="wall_s", errors="ignore")
                                        for root in (out, first)])


def test_a_record_of_other_paths_or_no_record_is_refused_writing_nothing(published, tmp_path):
    cfg, res, _ = published
    other = StudyConfig(profile="smoke", out=tmp_path / "out", data=tmp_path / "data", device="cpu",
                        progress=False, restore=res["record"])
    with pytest.raises(UserError, match="--out .* --data .* in their arguments"):
        runner.run(other, _profile())
    with pytest.raises(UserError, match="no record.json there"):
        runner.run(dataclasses.replace(other, restore=tmp_path), _profile())
    assert not (tmp_path / "out").exists()


def test_the_committed_record_is_the_default_profiles():
    """docs/results/record (the committed study) holds cells of the default profile as planned
    today: a profile edit that changes them must republish the answer, not orphan it."""
    record = Path(__file__).resolve().parents[3] / "docs" / "results" / "record" / "record.json"
    if not record.exists():
        pytest.skip("no committed record yet")
    manifest = json.loads(record.read_text())
    planned = {c.name: c.digest for c in plan(DEFAULT, Path(manifest["out"]), Path(manifest["data"]))}
    assert manifest["profile"] == "default" and manifest["cells"]
    assert {n: e["digest"] for n, e in manifest["cells"].items()} == {n: planned.get(n) for n in manifest["cells"]}
    packed = _unpack(record.parent, markers=True)
    for name in manifest["cells"]:
        assert f"cells/{marker_file(name)}" in packed


def test_a_revived_cell_runs_where_the_first_cell_that_needs_it_would():
    from evaluate.study.cells import Cell
    from evaluate.study.record import in_order_of_need

    # store, train and the selection inside the train's folder are revived (their files are not
    # here); early cells need only the store, the last one needs the train.
    cells = [Cell("collect/t", "collect", ("s",)),
             Cell("train/v/t/seed0", "train", ("t",), deps=("collect/t",)),
             Cell("select/v/t/seed0", "select", ("sel",), deps=("train/v/t/seed0", "collect/t")),
             Cell("train/v/t/seed2", "train", ("t2",), deps=("collect/t",)),
             Cell("prediction_error/v/t/seed2", "prediction_error", ("p2",), deps=("train/v/t/seed2",)),
             Cell("closed_loop/mts3/t/seed0", "closed_loop", ("m",), deps=("train/v/t/seed0",))]
    status = {c.name: {"status": "todo"} for c in cells}
    status["collect/t"]["revived"] = status["train/v/t/seed0"]["revived"] = True
    status["select/v/t/seed0"].update(revived=True, inside="train/v/t/seed0")
    order = [c.name for c in in_order_of_need(cells, status)]
    assert order == ["collect/t", "train/v/t/seed2", "prediction_error/v/t/seed2", "train/v/t/seed0",
                     "select/v/t/seed0", "closed_loop/mts3/t/seed0"]
    position = {name: i for i, name in enumerate(order)}
    assert all(position[d] < position[c.name] for c in cells for d in c.deps)
    status = {c.name: {"status": "todo"} for c in cells}  # nothing revived: plan order
    assert in_order_of_need(cells, status) == cells


def test_a_rerun_that_replaced_its_folder_forgets_the_restored_cells_inside_it(tmp_path, monkeypatch):
    """A revived training run replaces its folder, its restored selection inside included: the
    selection's marker must go even when the study stops before running it again (it was kept,
    and the next invocation took the selection for finished with its files gone)."""
    from evaluate.study.cells import Cell

    cells = [Cell("train/v/t/seed0", "train", ("t",), out=str(tmp_path / "runs" / "r")),
             Cell("select/v/t/seed0", "select", ("s",), deps=("train/v/t/seed0",),
                  out=str(tmp_path / "runs" / "r" / "selection"))]
    cells_dir = tmp_path / "cells"
    cells_dir.mkdir()
    for c in cells:
        (cells_dir / c.marker).write_text(json.dumps({"name": c.name, "status": "done", "digest": c.digest}))
    restored = {"status": "reused", "left_out": [str(tmp_path / "gone.pt")]}
    status = {"train/v/t/seed0": {"status": "todo", "revived": True, "restored": restored},
              "select/v/t/seed0": {"status": "todo", "revived": True, "inside": "train/v/t/seed0",
                                   "restored": restored}}
    clock = [0.0]
    monkeypatch.setattr(runner.time, "perf_counter", lambda: clock[0])

    def fake_run(stage, args, threads):
        clock[0] += 100.0  # the train takes the whole --stop-after
        return {"ok": True, "wall_s": 100.0, "error": "", "log": ""}

    monkeypatch.setattr(runner, "run_cell", fake_run)
    cfg = StudyConfig(profile="smoke", out=tmp_path, device="cpu", progress=False, stop_after=50.0)
    assert runner.execute(cells, cfg, cells_dir, status) == 1
    assert status["train/v/t/seed0"]["status"] == "done" and status["select/v/t/seed0"]["status"] == "not run"
    assert (cells_dir / cells[0].marker).exists() and not (cells_dir / cells[1].marker).exists()
    markers = runner.read_markers(cells_dir, cells)
    assert runner.initial_status(cells, markers)["select/v/t/seed0"]["status"] == "todo"


def test_a_finished_cell_whose_input_is_made_again_runs_again():
    """Digests cover a cell's own arguments: a store recorded to another recipe must not leave the
    models trained on the old one reused (the default's long-hold store went from 40 to 100 episodes)."""
    from evaluate.study.cells import Cell

    old = [Cell("collect/t", "collect", ("--episodes", "40")),
           Cell("train/v/t/seed0", "train", ("t",), deps=("collect/t",)),
           Cell("select/v/t/seed0", "select", ("s",), deps=("train/v/t/seed0",)),
           Cell("collect/u", "collect", ("u",)), Cell("train/v/u/seed0", "train", ("t", "u"), deps=("collect/u",))]
    markers = {c.name: {"status": "done", "digest": c.digest, "wall_s": 1.0} for c in old}
    new = [dataclasses.replace(old[0], argv=("--episodes", "100")), *old[1:]]
    status = runner.initial_status(new, markers)
    assert [status[c.name]["status"] for c in new] == ["todo", "todo", "todo", "reused", "reused"]
    assert status["train/v/t/seed0"]["stale"] == ["collect/t"] and status["select/v/t/seed0"]["stale"] == ["train/v/t/seed0"]
    assert [ln.split()[0] for ln in runner.listing(new, status).splitlines()] == ["reused", "reused", "todo", "stale", "stale"]
    assert all(s["status"] == "reused" for s in runner.initial_status(old, markers).values())


def test_list_numbers_the_cells_to_run_in_the_order_they_start_and_names_recomputed_inputs():
    from evaluate.study.cells import Cell

    cells = [Cell("collect/t", "collect", ("s",)),
             Cell("train/v/t/seed0", "train", ("t",), deps=("collect/t",)),
             Cell("train/v/t/seed1", "train", ("t1",), deps=("collect/t",)),
             Cell("prediction_error/v/t/seed1", "prediction_error", ("p1",), deps=("train/v/t/seed1",)),
             Cell("closed_loop/mts3/t/seed0", "closed_loop", ("m",), deps=("train/v/t/seed0",)),
             Cell("train/future/t/seed0", "train", ("f",), deps=("collect/t",))]
    status = {"collect/t": {"status": "reused"}, "train/v/t/seed0": {"status": "todo", "revived": True},
              "train/v/t/seed1": {"status": "todo"}, "prediction_error/v/t/seed1": {"status": "todo"},
              "closed_loop/mts3/t/seed0": {"status": "todo"}, "train/future/t/seed0": {"status": "unavailable"}}
    lines = [line.split("  [")[0].split() for line in runner.listing(cells, status).splitlines()]
    assert lines == [["reused", "collect/t"], ["unavailable", "train/future/t/seed0"],
                     ["todo", "#1", "train/v/t/seed1"], ["todo", "#2", "prediction_error/v/t/seed1"],
                     ["recompute", "#3", "train/v/t/seed0"], ["todo", "#4", "closed_loop/mts3/t/seed0"]]


def test_a_study_stopped_before_a_revived_cell_keeps_that_cell_finished(published, tmp_path):
    cfg, res, _ = published
    _fresh_clone(cfg)
    runner.run(dataclasses.replace(cfg, publish=None, restore=res["record"]), _profile())
    (cfg.out_path() / "cells" / marker_file(NEEDED)).unlink()
    again = runner.run(dataclasses.replace(cfg, publish=tmp_path / "docs", stop_after=0.0), _profile())
    states = {n: s["status"] for n, s in again["status"].items()}
    assert again["executed"] == 0 and states[NEEDED] == "not run"
    # The train and the store it needs were revived for NEEDED, which did not start: still finished.
    assert states["train/tawm-euler/lever-pull-v3/seed0"] == states["collect/lever-pull-v3"] == "reused"
    assert set(states.values()) == {"reused", "not run"} and list(states.values()).count("not run") == 1
    manifest = json.loads((tmp_path / "docs" / "results" / "record" / "record.json").read_text())
    assert set(manifest["cells"]) == set(states) - {NEEDED}


def test_a_recomputed_cell_is_checked_against_the_values_its_record_kept(tmp_path):
    rel, head, out = "runs/r/metrics.csv", "update,split,wall_s,metric,value\n", tmp_path / "out"
    (out / "runs" / "r").mkdir(parents=True)
    (out / rel).write_text(head + "500,val,1.0,reward,0.25\n")  # as the restore left it
    marker = {"stage": "train", "kept": [rel, "runs/r/config.json", "runs/r/selection/selection.csv"]}
    before = kept_values(marker, out)
    assert list(before) == [rel]  # the selection inside is not the training run's own
    (out / rel).write_text(head + "500,val,9.0,reward,0.25\n")
    assert reproduced(before, "train", out) is True  # its time aside
    (out / rel).write_text(head + "500,val,1.0,reward,0.2500001\n")
    assert reproduced(before, "train", out) is False
    (out / rel).unlink()
    assert reproduced(before, "train", out) is False
    assert kept_values({**marker, "kept": ["runs/r/config.json"]}, out) is None
    assert reproduced(None, "train", out) is None
    cells = pd.DataFrame({"cell": ["train/a", "select/a", "collect/t"], "reproduced": [False, True, None]})
    assert "`train/a`" in recomputed_line(cells) and "select/a" not in recomputed_line(cells)
    assert recomputed_line(cells.assign(reproduced=[True, True, None])) is None


def test_only_a_curve_point_still_reruns_the_selection_its_retrained_run_replaces(published, monkeypatch):
    cfg, res, _ = published
    _fresh_clone(cfg)
    runner.run(dataclasses.replace(cfg, publish=None, restore=res["record"]), _profile())
    point = NEEDED + "/update2"
    (cfg.out_path() / "cells" / marker_file(point)).unlink()
    calls = _ran(monkeypatch)
    again = runner.run(dataclasses.replace(cfg, publish=None, only=(point,)), _profile())
    run = cfg.out_path() / "runs" / "tawm-euler-lever-pull-v3-seed0"
    assert calls.count(str(run)) == 2  # the training run, then the selection that lay inside its folder
    assert (run / "selection" / "selection.csv").exists()
    assert again["status"]["select/tawm-euler/lever-pull-v3/seed0"]["status"] == "done"
