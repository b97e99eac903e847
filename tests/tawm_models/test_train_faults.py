"""The trainer and checkpoints against bad stores, bad outputs, Ctrl-C and foreign stores."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tawm_data.common.errors import UserError
from tawm_data.resampling.resample import Dataset
from tawm_models import train as train_module
from tawm_models.checkpoint import load_checkpoint, other_store_note, save_checkpoint
from tests.conftest import TINY_SPLIT_ARGS, run_cli
from tests.tawm_data.faults import copy_store, one_line, set_rows, unwritable_folder
from tests.tawm_models.wm_helpers import one_thread  # noqa: F401

pytestmark = pytest.mark.usefixtures("one_thread")

TINY = ["--updates", "4", "--batch-size", "8", "--log-every", "2", "--checkpoint-every", "2", "--threads", "1",
        "--no-progress", "--arch.enc-dim", "32", "--arch.mlp-dim", "32", "--arch.latent-dim", "16", "--arch.num-q", "2",
        *TINY_SPLIT_ARGS]


def _train(monkeypatch, capsys, store, out, *args):
    return run_cli(monkeypatch, capsys, train_module.main, "train", "--store", store, "--out", out, *TINY, *args)


def test_train_refuses_a_store_with_nan_actions(tiny_store, tmp_path, monkeypatch, capsys):
    store = copy_store(tiny_store, tmp_path / "s.zarr")
    set_rows(store, "action", 11, np.nan, reseal=True)
    code, _, err = _train(monkeypatch, capsys, store, tmp_path / "run")
    assert code == 2 and "data/action is NaN" in err and one_line(err), err
    assert not (tmp_path / "run").exists()


def test_dt_high_past_the_longest_hold_is_refused(tiny_store, tmp_path, monkeypatch, capsys):
    code, _, err = _train(monkeypatch, capsys, tiny_store, tmp_path / "run", "--dt.high", "200ms")
    assert code == 2 and "--dt.high 200ms is beyond the data" in err and "at most 50ms" in err and one_line(err), err
    assert not (tmp_path / "run").exists()


def test_out_naming_a_file_or_an_unwritable_folder_is_one_line(tiny_store, tmp_path, monkeypatch, capsys):
    unwritable = unwritable_folder(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for out, extra in ((blocker, ["--overwrite"]), (blocker, ["--resume"]), (blocker / "run", []),
                       (unwritable / "run", [])):
        code, _, err = _train(monkeypatch, capsys, tiny_store, out, *extra)
        assert code == 2 and one_line(err) and ("is a file" in err or "cannot write under" in err), (out, extra, err)
    assert blocker.read_text() == "x"


def test_ctrl_c_is_one_line_naming_the_checkpoint_to_resume_from(tiny_store, tmp_path, monkeypatch, capsys):
    save = train_module._save

    def save_then_interrupt(run, out, done, *rest):
        save(run, out, done, *rest)
        raise KeyboardInterrupt

    monkeypatch.setattr(train_module, "_save", save_then_interrupt)
    out = tmp_path / "run"
    code, _, err = _train(monkeypatch, capsys, tiny_store, out)
    assert code == 130 and "Traceback" not in err
    assert err.strip().splitlines()[-1] == (f"interrupted: kept {out} with its checkpoints up to update 2; "
                                            "rerun the same command with --resume to continue from there")
    monkeypatch.setattr(train_module, "_save", save)
    code, _, err = _train(monkeypatch, capsys, tiny_store, out, "--resume")
    assert code == 0 and load_checkpoint(out)["update"] == 4, err


def test_a_checkpoint_with_non_finite_weights_is_refused(tmp_path):
    path = save_checkpoint(tmp_path / "c.pt", {"kind": "tawm", "learner": {"model": {"w": torch.tensor([1.0, np.nan])}}})
    with pytest.raises(UserError, match=r"non-finite weights \(learner.model.w\)"):
        load_checkpoint(path)


def test_a_checkpoint_of_another_store_is_refused_unless_allowed(tiny_store, small_store):
    ds, other = Dataset.load(tiny_store), Dataset.load(small_store)
    ckpt = {"dataset": {"path": str(tiny_store), "physics_dt": ds.physics_dt, "fingerprint": ds.fingerprint}}
    assert other_store_note(ckpt, ds, "c.pt") == ""
    with pytest.raises(UserError, match="was trained on .*not on .*--allow-other-store"):
        other_store_note(ckpt, other, "c.pt")
    note = other_store_note(ckpt, other, "c.pt", allow_other_store=True)
    assert note.startswith("scored on another store") and ds.fingerprint[:12] in note
    other_h = {"dataset": {**ckpt["dataset"], "physics_dt": 0.001}}
    with pytest.raises(UserError, match="h = 1 ms"):
        other_store_note(other_h, ds, "c.pt")
