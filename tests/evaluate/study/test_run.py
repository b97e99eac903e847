"""``evaluate.study`` end to end on a trimmed smoke profile: every stage and cell kind runs, a cell
with an invalid argument is reported while the others finish, a rerun runs nothing that finished,
options that do not exist yet are listed as not available. The whole smoke profile is slow."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pandas as pd
import pytest

from evaluate.study import runner
from evaluate.study.cells import STAGES, STUDY_VERSION
from evaluate.study.config import StudyConfig
from evaluate.study.profiles import SMOKE, Variant
from tawm_data.common.errors import UserError

BAD = Variant("fixed-bad", ("--model", "fixed", "--dt.fixed", "25ms", "--updates", "0"), "baseline", 25.0)
FUTURE = Variant("tawm-future", ("--model", "tawm", "--no-such-option", "1"), "time-aware",
                 requires="a future option: --no-such-option")
KEEP = ("tawm-euler", "fixed-25ms", "mts3")


def _profile(bad: bool = True):
    variants = tuple(v for v in SMOKE.variants if v.name in KEEP) + (FUTURE,) + ((BAD,) if bad else ())
    return dataclasses.replace(SMOKE, variants=variants, collect_args=("--episodes", "4", "--physics-dt", "2.5ms"))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    cfg = StudyConfig(profile="smoke", out=root / "out", data=root / "data", device="cpu", progress=False)
    return cfg, runner.run(cfg, _profile())


def _states(res) -> dict[str, str]:
    return {name: s["status"] for name, s in res["status"].items()}


def test_every_stage_runs_and_the_report_answers_from_its_tables(study):
    cfg, res = study
    states = _states(res)
    bad = {n for n in states if "fixed-bad" in n}
    gated = {n for n in states if "tawm-future" in n}
    assert {states[n] for n in gated} == {"unavailable"}
    assert all(states[n] == "done" for n in states if n not in bad | gated), states
    stages = {n.split("/")[0] for n, s in states.items() if s == "done"}
    assert stages == set(STAGES)
    assert (out_tables := cfg.out_path() / "spectral" / "lever-pull-v3" / "summary.csv").exists(), out_tables
    assert any("/update2" in n and states[n] == "done" for n in states)  # learning-curve cells
    out = cfg.out_path()
    report = (out / "report.md").read_text()
    for q in ("## 1.", "## 2.", "## 3.", "authors' logs", "not there yet: needs a future option: --no-such-option"):
        assert q in report
    for name in ("cells", "one_step_error", "success", "learning_curves", "paper_comparison", "episodes",
                 "prediction_error", "validation"):
        assert (out / "tables" / f"{name}.parquet").exists() and (out / "tables" / f"{name}.csv").exists()
    for fig in ("error_vs_dt", "success_vs_dt", "learning_curves"):
        assert (out / "figures" / f"{fig}.png").stat().st_size > 0
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["study_version"] == STUDY_VERSION and "git_commit" in prov
    chosen = pd.read_parquet(out / "tables" / "selection.parquet").query("chosen")
    assert set(chosen.variant) == {"tawm-euler", "fixed-25ms"} and set(chosen["update"]) <= {2, 4}
    assert "## Controller checkpoints" in report
    curves = pd.read_parquet(out / "tables" / "learning_curves.parquet")
    assert set(curves.variant) == {"tawm-euler", "fixed-25ms"} and set(curves["update"]) == {2, 4}


def test_a_failing_cell_is_reported_and_its_dependents_skipped(study):
    cfg, res = study
    status = res["status"]
    failed = status["train/fixed-bad/lever-pull-v3/seed0"]
    assert failed["status"] == "failed" and "--updates must be at least 1" in failed["error"]
    dependents = [n for n in status if "fixed-bad" in n and not n.startswith("train/")]
    assert dependents and all(status[n]["status"] == "skipped" for n in dependents)
    assert all("train/fixed-bad/lever-pull-v3/seed0" in status[n]["error"] for n in dependents)
    cells = pd.read_parquet(cfg.out_path() / "tables" / "cells.parquet").set_index("cell")
    assert "--updates must be at least 1" in cells.loc["train/fixed-bad/lever-pull-v3/seed0", "error"]
    assert "--updates must be at least 1" in (cfg.out_path() / "report.md").read_text()


def test_a_rerun_runs_nothing_that_finished(study, monkeypatch):
    cfg, _ = study
    calls: list[list[str]] = []
    real = runner.run_cell
    monkeypatch.setattr(runner, "run_cell", lambda stage, args, threads: calls.append(args) or real(stage, args, threads))
    markers = sorted((cfg.out_path() / "cells").glob("*.json"))
    stamps = {p: p.stat().st_mtime_ns for p in markers}
    again = runner.run(cfg, _profile())
    assert again["executed"] == 1 and len(calls) == 1  # only the failed cell is tried again
    assert "fixed-bad" in " ".join(calls[0])
    changed = [p.name for p in markers if p.stat().st_mtime_ns != stamps[p]]
    assert changed == ["train__fixed-bad__lever-pull-v3__seed0.json"]
    calls.clear()
    clean = runner.run(cfg, _profile(bad=False))
    assert clean["executed"] == 0 and calls == []
    assert {s["status"] for s in clean["status"].values()} == {"reused", "unavailable"}


def test_a_rewritten_report_names_its_invocation_apart_from_how_the_cells_ran(study):
    cfg, _ = study
    again = runner.run(dataclasses.replace(cfg, workers=2, threads=3), _profile(bad=False))
    assert again["executed"] == 0
    header = (cfg.out_path() / "report.md").read_text()
    finished = sum(s["status"] == "reused" for s in again["status"].values())
    assert "by an invocation of" in header and "s with 2 worker(s) × 3 thread(s)." in header
    assert f"cells run {finished} with 1 worker(s) × 1 thread(s)" in header


def test_stop_after_starts_nothing_more_and_names_what_did_not_run(tmp_path):
    cfg = StudyConfig(profile="smoke", out=tmp_path / "out", data=tmp_path / "data", device="cpu", progress=False,
                      stop_after=0.0)
    res = runner.run(cfg, _profile(bad=False))
    states = _states(res)
    assert res["executed"] == 0 and set(states.values()) == {"not run", "unavailable"}
    report = (cfg.out_path() / "report.md").read_text()
    assert "cells not run" in report and "- `train/tawm-euler/lever-pull-v3/seed0`" in report
    assert "Not answered" in report


def test_list_shows_states_and_runs_nothing(study, capsys, monkeypatch):
    cfg, _ = study
    monkeypatch.setattr(runner, "run_cell", lambda *a: pytest.fail("--list ran a cell"))
    runner.run(dataclasses.replace(cfg, list=True), _profile(bad=False))
    out = capsys.readouterr().out
    assert "reused             collect/lever-pull-v3" in out and "unavailable        train/tawm-future" in out
    assert "0 cell(s) to run: about 0.0 h of cell time" in out


def test_what_is_left_is_priced_by_the_finished_cells_of_its_kind():
    from evaluate.study.cells import Cell

    def train(seed):
        return Cell(f"train/v/t/seed{seed}", "train", (str(seed),), facts={"role": "time-aware"})

    curve = Cell("closed_loop/ours/v/t/seed0/update2", "closed_loop", ("c",), facts={"protocol": "ours", "final": False})
    cells = [train(0), train(1), train(2), train(3), curve]
    status = {"train/v/t/seed0": {"status": "reused", "wall_s": 1800.0}, "train/v/t/seed1": {"status": "done", "wall_s": 5400.0},
              "train/v/t/seed2": {"status": "todo"}, "train/v/t/seed3": {"status": "not run"}, curve.name: {"status": "todo"}}
    text = runner.remaining(cells, status, workers=2)
    assert text.startswith("3 cell(s) to run: about 2.0 h of cell time, 1.0 h wall with --workers 2")
    assert text.endswith("; 1 of kinds not finished yet are not in it\nby variant (h of cell time): train 2.0")
    assert "variants with none" not in text
    # Nothing finished of any kind left (a fresh `paper` folder): no "0.0 h" that reads as free.
    nothing = {c.name: {"status": "todo"} for c in cells}
    assert runner.remaining(cells, nothing, workers=2) == (
        "5 cell(s) to run: none priced, no cell of their kinds (stage, protocol, reference, curve point) has "
        "finished in this folder yet")

    # Per variant where it has finished cells of the kind: a dear variant is not priced like a cheap one.
    def run(variant, seed):
        return Cell(f"train/{variant}/t/seed{seed}", "train", (variant, str(seed)), facts={"variant": variant})

    cells = [run("cheap", 0), run("dear", 0), run("cheap", 1), run("cheap", 2), run("dear", 1), run("new", 0)]
    status = {c.name: {"status": "todo"} for c in cells}
    status |= {"train/cheap/t/seed0": {"status": "done", "wall_s": 600.0}, "train/dear/t/seed0": {"status": "done", "wall_s": 6600.0}}
    text = runner.remaining(cells, status, workers=1)
    # 2 × cheap 600 + dear 6600 + new at the kind's median (3600) = 11400 s (priced alike: 4 × 3600)
    assert text.startswith("4 cell(s) to run: about 3.2 h of cell time"), text
    assert "; 1 of variants with none of their kind finished (new) at their kind's median" in text
    assert text.endswith("\nby variant (h of cell time): dear 1.8, new 1.0, cheap 0.3"), text


@pytest.mark.slow
def test_the_whole_smoke_profile_through_the_cli(tmp_path):
    res = subprocess.run([sys.executable, "-m", "evaluate.study", "--profile", "smoke", "--out", str(tmp_path / "out"),
                          "--data", str(tmp_path / "data"), "--device", "cpu", "--no-progress"],
                         capture_output=True, text=True, timeout=1200)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "failed" not in res.stdout and "report:" in res.stdout
    cells = pd.read_parquet(tmp_path / "out" / "tables" / "cells.parquet")
    assert set(cells.status) == {"done"}  # the time-consistency options exist: every variant runs
    assert "collect/lever-pull-v3/long-holds" in set(cells.cell)  # the authors' configuration's store


def test_publish_copies_the_report_and_its_figures(study, tmp_path):
    from evaluate.study.report import publish

    cfg, _ = study
    path = publish(cfg.out_path(), tmp_path / "docs")
    text = path.read_text()
    assert path.name == "results.md" and "](results/success_vs_dt.png)" in text and "](figures/" not in text
    published = {p.name for p in (tmp_path / "docs" / "results").iterdir()}
    assert {p for p in published if p.endswith(".png")} == \
        {"error_vs_dt.png", "learning_curves.png", "overview.png", "success_vs_dt.png"}
    assert {"checkpoints.csv", "success.csv", "cells.csv"} <= published and "](appendix/" not in text
    assert "Machine: " in text and "Commit " in text


@pytest.mark.slow
def test_cells_run_in_worker_processes(tmp_path):
    profile = dataclasses.replace(SMOKE, variants=(), collect_args=("--episodes", "4", "--physics-dt", "2.5ms"))
    cfg = StudyConfig(profile="smoke", out=tmp_path / "out", data=tmp_path / "data", workers=2, device="cpu",
                      progress=False)
    res = runner.run(cfg, profile)
    assert res["executed"] == 4 and {s["status"] for s in res["status"].values()} == {"done"}
    assert runner.run(cfg, profile)["executed"] == 0


@pytest.mark.slow
def test_cells_run_on_a_dask_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    profile = dataclasses.replace(SMOKE, variants=(), collect_args=("--episodes", "4", "--physics-dt", "2.5ms"))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        cfg = StudyConfig(profile="smoke", out=tmp_path / "out", data=tmp_path / "data", scheduler=cluster.scheduler_address,
                          device="cpu", progress=False)
        res = runner.run(cfg, profile)
    assert res["executed"] == 4 and {s["status"] for s in res["status"].values()} == {"done"}


def test_no_more_cells_are_in_flight_than_workers(tmp_path, monkeypatch):
    """A cell waiting in a process pool's queue cannot be cancelled, so one submitted beyond the
    workers would still start after --stop-after; the runner keeps none waiting."""
    import contextlib
    import time
    from concurrent.futures import ThreadPoolExecutor

    from evaluate.study.cells import Cell
    from tawm_data.common import executors

    submitted, busiest = [], [0]

    class Recording(ThreadPoolExecutor):
        def submit(self, fn, /, *args, **kwargs):
            busiest[0] = max(busiest[0], 1 + sum(not f.done() for f in submitted))
            submitted.append(super().submit(fn, *args, **kwargs))
            return submitted[-1]

    @contextlib.contextmanager
    def pool(scheduler, workers):
        with Recording(max_workers=workers) as p:
            yield p

    def slow(stage, args, threads):
        time.sleep(0.2)
        return {"ok": True, "wall_s": 0.2, "error": "", "log": ""}

    monkeypatch.setattr(executors, "executor", pool)
    monkeypatch.setattr(runner, "run_cell", slow)
    cells = [Cell(f"train/v/t/seed{i}", "train", (str(i),)) for i in range(6)]
    status = {c.name: {"status": "todo"} for c in cells}
    cells_dir = tmp_path / "cells"
    cells_dir.mkdir()
    cfg = StudyConfig(profile="smoke", out=tmp_path, device="cpu", progress=False, workers=2)
    assert runner.execute(cells, cfg, cells_dir, status) == 6
    assert busiest[0] == 2


def test_only_runs_the_matching_cells_and_what_they_need(tmp_path, capsys):
    cfg = StudyConfig(profile="smoke", out=tmp_path / "out", data=tmp_path / "data", device="cpu", progress=False,
                      only=("spectral/*",))
    runner.run(dataclasses.replace(cfg, list=True), _profile(bad=False))
    listed = capsys.readouterr().out
    assert "collect/lever-pull-v3" in listed and "spectral/lever-pull-v3" in listed and "train/" not in listed
    states = _states(runner.run(cfg, _profile(bad=False)))
    ran = {n for n, s in states.items() if s == "done"}
    assert ran == {n for n in states if n.startswith(("collect/", "spectral/"))} and ran
    assert {states[n] for n in states if n.startswith("train/")} <= {"not run", "unavailable"}
    with pytest.raises(UserError, match="matches no cell"):
        runner.run(dataclasses.replace(cfg, only=("nothing/*",)), _profile(bad=False))
