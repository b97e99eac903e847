"""End-to-end runs of the collect and verify CLIs, and their refusals of bad input."""

import os
import subprocess
import sys

import numpy as np
import pytest

from tawm_data.storage.store import Store

SMALL = ["--episodes", "2", "--episode-length", "0.1s", "--workers", "1"]


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_collect_then_verify_end_to_end_with_two_tasks_and_workers(tmp_path):
    out = tmp_path / "stores"
    res = run("tawm_data.collect", "--task", "hammer-v3", "basketball-v3", "--episodes", "3",
              "--episode-length", "0.1s", "--physics-dt", "1ms", "--workers", "2", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert "recorded 6 episodes" in res.stdout and "rows/s" in res.stdout
    for task in ("hammer-v3", "basketball-v3"):
        ok = run("tawm_data.verify", str(out / f"{task}.zarr"))
        assert ok.returncode == 0 and ok.stdout.startswith("OK"), ok.stdout + ok.stderr
        assert Store(out / f"{task}.zarr").physics_dt == 0.001


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path):
    from tests.conftest import record_store

    a = Store(record_store(tmp_path / "a.zarr", episodes=3, length=0.2, seed=7)).digests()
    b = Store(record_store(tmp_path / "b.zarr", episodes=3, length=0.2, seed=7, workers_override=2)).digests()
    c = Store(record_store(tmp_path / "c.zarr", episodes=3, length=0.2, seed=8)).digests()
    assert a == b
    assert a["data/sim_state"] != c["data/sim_state"]


BAD = [
    (["--physics-dt", "0.5"], "needs a unit"),
    (["--physics-dt", "5ms"], "out of range"),
    (["--task", "asembly-v3"], "did you mean 'assembly-v3'"),
    (["--episodes", "0"], "--episodes must be positive"),
    (["--policy", "expret"], "unknown --policy"),
    (["--mix", "random=0.5,expert=0.2"], "sum to 1"),
    (["--schedule", "weekly"], "unknown --schedule"),
    (["--decisions", "100"], "--decisions counts control periods"),
    (["--schedule", "period", "--period-draw", "choice"], "needs --periods"),
    (["--schedule", "period", "--period-draw", "choice", "--periods", "10ms", "3.3ms"], "--periods"),
    (["--schedule", "period", "--min-hold", "60ms", "--max-hold", "50ms"], "--min-hold <= --max-hold"),
    (["--schedule", "fixed", "--decisions", "-1"], "--decisions must be >= 0"),
]


@pytest.mark.parametrize(("args", "message"), BAD)
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "x.zarr"
    res = run("tawm_data.collect", "--task", "reach-v3", *SMALL, "--out", str(out), *args)
    assert res.returncode == 2 and message in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert not out.exists()


def test_existing_store_is_refused_unless_resume_or_overwrite(tmp_path, tiny_store):
    import shutil

    out = tmp_path / "lever-pull-v3.zarr"
    shutil.copytree(tiny_store, out)
    before = Store(out).digests()
    res = run("tawm_data.collect", "--task", "lever-pull-v3", *SMALL, "--out", str(out))
    assert res.returncode == 2 and "pass --resume" in res.stderr
    res = run("tawm_data.collect", "--task", "lever-pull-v3", *SMALL, "--out", str(out), "--resume")
    assert res.returncode == 2 and "other arguments (episode_length, episodes)" in res.stderr
    assert Store(out).digests() == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_output_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    res = run("tawm_data.collect", "--task", "reach-v3", *SMALL, "--out", str(locked / "s.zarr"))
    assert res.returncode == 2 and "cannot write" in res.stderr


def test_unwritable_output_under_a_file_is_refused(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    res = run("tawm_data.collect", "--task", "reach-v3", *SMALL, "--out", str(blocker / "s.zarr"))
    assert res.returncode == 2 and "cannot write" in res.stderr


def test_other_schema_version_is_refused(tmp_path, tiny_store):
    import json
    import shutil

    out = tmp_path / "lever-pull-v3.zarr"
    shutil.copytree(tiny_store, out)
    meta = json.loads((out / "zarr.json").read_text())
    meta["attributes"]["schema"] = "tawm-store/9"
    (out / "zarr.json").write_text(json.dumps(meta))
    res = run("tawm_data.verify", str(out))
    assert res.returncode == 2 and "schema 'tawm-store/9'" in res.stderr


def test_stop_on_success_ends_episodes_at_their_first_success(tmp_path):
    from tests.conftest import record_store

    # mixed holds: both expert episodes succeed within 2 s (the second one does not under aligned's 20-50 ms holds)
    path = record_store(tmp_path / "s.zarr", task="reach-v3", episodes=2, length=2.0,
                        policy="expert", stop_on_success=True, schedule="mixed")
    store = Store(path)
    success = store.data("success")
    for a, b in zip(store.episode_starts(), store.episode_ends, strict=True):
        assert success[b - 1] and not success[a : b - 1].any()
    assert np.all(store.meta("success"))


def test_dask_scheduler_runs_the_same_episodes(tmp_path, tiny_store):
    distributed = pytest.importorskip("distributed")
    from tests.conftest import TINY_LENGTH_S, record_store

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        path = record_store(tmp_path / "d.zarr", length=TINY_LENGTH_S, scheduler=cluster.scheduler_address)
    assert Store(path).digests() == Store(tiny_store).digests()


def test_period_store_holds_one_period_per_episode_for_its_decisions(tmp_path):
    out = tmp_path / "p.zarr"
    res = run("tawm_data.collect", "--task", "reach-v3", "--episodes", "4", "--workers", "1", "--physics-dt", "2.5ms",
              "--schedule", "period", "--period-draw", "choice", "--periods", "10ms", "50ms", "--decisions", "30",
              "--episode-length", "0.5s", "--out", str(out))
    assert res.returncode == 0, res.stderr
    store = Store(out)
    hold = store.data("hold")
    for start, end, label in zip(store.episode_starts(), store.episode_ends, store.meta("schedule"), strict=True):
        k = {"period:4": 4, "period:20": 20}[str(label)]
        steps = end - start - 1
        assert steps == k * max(30, -(-200 // k))  # 30 decisions, but never under 0.5 s (200 steps of 2.5 ms)
        assert (np.bincount(hold[start:end - 1]) == k).all()  # a new action at every period
    assert store.attrs["config"]["decisions"] == 30 and store.attrs["config"]["period_draw"] == "choice"
    listing = run("tawm_data.inspect", str(out), "--dt", "10ms")
    assert listing.returncode == 0 and "episodes per control-period band" in listing.stdout, listing.stderr
