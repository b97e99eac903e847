"""Damaged stores, kills inside creation, Ctrl-C and bad input: each ends in one line,
nothing is written over a store that does not verify, and readers refuse what verify would."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from tawm_data.collect import main as collect_main
from tawm_data.common.errors import UserError
from tawm_data.export import main as export_main
from tawm_data.inspect import main as inspect_main
from tawm_data.recording import jobs
from tawm_data.resampling.resample import Dataset
from tawm_data.storage.integrity import seal, verify
from tawm_data.storage.store import Layout, Store, staging_path
from tawm_data.verify import main as verify_main
from tests.conftest import run_cli
from tests.tawm_data.faults import (
    TINY_STORE_ARGS,
    chunk_files,
    closed_port,
    copy_store,
    first_hold,
    one_line,
    set_rows,
    unwritable_folder,
)

SMALL = ["--task", "reach-v3", "--episodes", "2", "--episode-length", "0.1s", "--workers", "1"]


# -- 1. resume never seals a damaged store ----------------------------------------------------------
def test_resume_refuses_a_finished_store_with_a_deleted_chunk(tmp_path, tiny_store, monkeypatch, capsys):
    path = copy_store(tiny_store, tmp_path / "lever-pull-v3.zarr")
    chunk_files(path, "data/frame")[0].unlink()
    manifest = Store(path, checked=False).attrs["manifest"]
    code, _, err = run_cli(monkeypatch, capsys, collect_main, "collect", *TINY_STORE_ARGS, "--out", path, "--resume")
    assert code == 2 and "fails verification" in err and one_line(err), err
    assert Store(path, checked=False).attrs["manifest"] == manifest and verify(Store(path, checked=False))


def test_verify_sees_nan_frames_even_under_a_matching_manifest(tmp_path, tiny_store):
    path = copy_store(tiny_store, tmp_path / "s.zarr")
    chunk_files(path, "data/frame")[0].unlink()  # reads back as the fill value, NaN
    Store(path, mode="a").write_manifest()  # what collect --resume used to do here
    problems = verify(Store(path, checked=False))
    assert any("data/frame has non-finite values" in p for p in problems), problems


def test_seal_refuses_rows_that_break_the_invariants(tmp_path, tiny_store):
    path = copy_store(tiny_store, tmp_path / "s.zarr")
    set_rows(path, "action", 3, np.full(4, 7.0, np.float32))
    store = Store(path, mode="a")
    store.set_attrs(manifest=None)
    with pytest.raises(UserError, match=r"outside \[-1, 1\]"):
        seal(store)
    assert Store(path, checked=False).attrs["manifest"] is None


# -- 2. a store with no visible episode, a damaged episode_ends chunk -----------------------------------
def _empty_store(tiny_store, path):
    src = Store(tiny_store)
    layout = Layout(src.root["data/sim_state"].shape[1], src.root["meta/rand_vec"].shape[1])
    Store.create(path, layout, {k: src.attrs[k] for k in ("task", "physics_dt", "state_spec", "versions")})
    return path


def test_a_store_with_no_episode_gets_a_verdict(tmp_path, tiny_store, monkeypatch, capsys):
    path = _empty_store(tiny_store, tmp_path / "e.zarr")
    code, out, err = run_cli(monkeypatch, capsys, verify_main, "verify", path)
    assert code == 1 and "no sha256 manifest" in out and "Traceback" not in err
    code, out, err = run_cli(monkeypatch, capsys, inspect_main, "inspect", path)
    assert code == 1 and "episodes 0" in out and "integrity FAIL" in out, err


def test_a_damaged_episode_ends_chunk_is_one_line_everywhere(tmp_path, tiny_store, monkeypatch, capsys):
    path = copy_store(tiny_store, tmp_path / "lever-pull-v3.zarr")
    chunk = chunk_files(path, "meta/episode_ends")[0]
    raw = bytearray(chunk.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    chunk.write_bytes(bytes(raw))
    for main, args in ((verify_main, [path]), (inspect_main, [path]),
                       (collect_main, [*TINY_STORE_ARGS, "--out", path, "--resume"])):
        code, _, err = run_cli(monkeypatch, capsys, main, "cli", *args)
        assert code == 2 and "meta/episode_ends cannot be read" in err and one_line(err), err


# -- 3. a kill inside store creation -------------------------------------------------------------------
DIE_IN_CREATE = """
import os, signal, sys, zarr
create, calls = zarr.Group.create_array, [0]
def dying(self, *args, **kwargs):
    calls[0] += 1
    if calls[0] == 8:  # half of the store's arrays exist
        os.kill(os.getpid(), signal.SIGKILL)
    return create(self, *args, **kwargs)
zarr.Group.create_array = dying
from tawm_data.collect import main
sys.argv = ["collect", *sys.argv[1:]]
main()
"""


def test_a_kill_inside_store_creation_leaves_nothing_at_the_path(tmp_path):
    out = tmp_path / "r.zarr"
    killed = subprocess.run([sys.executable, "-c", DIE_IN_CREATE, *SMALL, "--out", str(out)],
                            capture_output=True, text=True, timeout=300)
    assert killed.returncode == -9, killed.stderr
    assert not out.exists() and staging_path(out).exists()
    resumed = subprocess.run([sys.executable, "-m", "tawm_data.collect", *SMALL, "--out", str(out), "--resume"],
                             capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert verify(Store(out)) == [] and Store(out).n_episodes == 2 and not staging_path(out).exists()


# -- 5. readers refuse a store that does not verify --------------------------------------------------------
@pytest.mark.parametrize(("key", "rows", "value", "reseal", "message"), [
    ("action", 5, np.nan, True, "NaN exactly on episodes' last rows"),
    ("action", "hold", 1.5, True, r"outside \[-1, 1\]"),
    ("frame", 7, np.nan, True, "data/frame has non-finite values"),
    ("frame", 7, 0.25, False, "data/frame does not match its sha256"),
])
def test_readers_refuse_a_damaged_store_in_one_line(tmp_path, tiny_store, key, rows, value, reseal, message):
    path = copy_store(tiny_store, tmp_path / "s.zarr")
    set_rows(path, key, first_hold(path) if rows == "hold" else rows, value, reseal)
    with pytest.raises(UserError, match=message):
        Dataset.load(path)  # train and prediction_error
    with pytest.raises(UserError, match=message) if key == "frame" else _nothing():
        Store(path).data("frame")  # spectral reads the frames through the Store


def test_readers_and_verify_refuse_a_nan_goal(tmp_path, tiny_store):
    import zarr

    path = copy_store(tiny_store, tmp_path / "s.zarr")
    zarr.open_group(str(path), mode="r+")["meta/goal"][1] = np.nan
    Store(path, mode="a").write_manifest()
    with pytest.raises(UserError, match="meta/goal has non-finite values in 1 episodes"):
        Dataset.load(path)
    assert any("meta/goal" in p for p in verify(Store(path, checked=False)))


def test_readers_refuse_an_unfinished_store(tmp_path, tiny_store):
    path = copy_store(tiny_store, tmp_path / "s.zarr")
    Store(path, mode="a").set_attrs(manifest=None)
    with pytest.raises(UserError, match="no sha256 manifest.*--resume"):
        Dataset.load(path)


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


# -- 4/8. executor and bad input: one line, nothing written ----------------------------------------
BAD = [
    (["--physics-dt", "1ms", "--max-hold", "1.5ms"], "--max-hold = 1.5ms is not a whole multiple"),
    (["--workers", "-1"], "--workers must be >= 0"),
    (["--episodes", "1000000000"], "GB on disk"),
    (["--episode-length", "200000s"], "GB"),
]


@pytest.mark.parametrize(("args", "message"), BAD)
def test_bad_collect_input_is_one_line_and_writes_nothing(tmp_path, monkeypatch, capsys, args, message):
    out = tmp_path / "x.zarr"
    code, _, err = run_cli(monkeypatch, capsys, collect_main, "collect", *SMALL, "--out", out, *args)
    assert code == 2 and message in err and one_line(err), err
    assert not out.exists() and not staging_path(out).exists()


def test_an_unreachable_scheduler_is_one_line_and_leaves_no_store(tmp_path, monkeypatch, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "x.zarr"
    address = f"tcp://127.0.0.1:{closed_port()}"
    code, _, err = run_cli(monkeypatch, capsys, collect_main, "collect", *SMALL, "--out", out, "--scheduler", address)
    assert code == 2 and "no Dask scheduler answers" in err and one_line(err), err
    assert not out.exists()


def test_out_naming_a_file_is_one_line(tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "x.zarr"
    blocker.write_text("not a store")
    for extra in (["--overwrite"], ["--resume"], []):
        code, _, err = run_cli(monkeypatch, capsys, collect_main, "collect", *SMALL, "--out", blocker, *extra)
        assert code == 2 and one_line(err), err
        assert blocker.read_text() == "not a store"
    code, _, err = run_cli(monkeypatch, capsys, export_main, "export", "--import-hdf5", blocker, "--out",
                           blocker / "s.zarr")
    assert code == 2 and one_line(err), err


def test_unwritable_outputs_are_one_line(tmp_path, tiny_store, monkeypatch, capsys):
    unwritable = unwritable_folder(tmp_path)
    code, _, err = run_cli(monkeypatch, capsys, collect_main, "collect", *SMALL, "--out", unwritable / "x.zarr")
    assert code == 2 and "cannot write under" in err and one_line(err), err
    code, _, err = run_cli(monkeypatch, capsys, export_main, "export", tiny_store, "--format", "hdf5",
                           "--out", unwritable / "x.hdf5")
    assert code == 2 and "cannot write under" in err and one_line(err), err


# -- 7. Ctrl-C -------------------------------------------------------------------------------------
def test_ctrl_c_in_collect_is_one_line_and_resume_finishes(tmp_path, monkeypatch, capsys):
    out, ref = tmp_path / "s.zarr", tmp_path / "ref.zarr"
    write, calls = jobs._write, [0]

    def interrupted(store, ep, report):
        calls[0] += 1
        if calls[0] == 2:
            raise KeyboardInterrupt
        write(store, ep, report)

    monkeypatch.setattr(jobs, "_write", interrupted)
    code, _, err = run_cli(monkeypatch, capsys, collect_main, "collect", *SMALL, "--out", out)
    assert code == 130 and "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith(f"interrupted: kept 1 of 2 episodes in {out}; rerun the same "
                                                   "command with --resume"), err
    monkeypatch.setattr(jobs, "_write", write)
    assert run_cli(monkeypatch, capsys, collect_main, "collect", *SMALL, "--out", out, "--resume")[0] == 0
    assert run_cli(monkeypatch, capsys, collect_main, "collect", *SMALL, "--out", ref)[0] == 0
    assert Store(out).digests() == Store(ref).digests()
