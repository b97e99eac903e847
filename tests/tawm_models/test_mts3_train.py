"""``python -m tawm_models.train --model mts3``: CLI, checkpoint contents, normalisation from the
training split, resume, and the one-line refusal of a store without long enough sequences."""

from __future__ import annotations

import csv
import subprocess
import sys
from dataclasses import replace

import pytest
import torch
import tyro

from tawm_data.common.errors import UserError
from tawm_data.resampling.resample import Dataset
from tawm_models.checkpoint import load_checkpoint, load_world_model
from tawm_models.config import TrainConfig, train_config_from_dict
from tawm_models.mts3.data import longest_sequence, training_normalisation
from tawm_models.train import train
from tests.conftest import TINY_SPLIT_ARGS
from tests.tawm_models.mts3_helpers import TRAIN_DT, mts3_cfg
from tests.tawm_models.wm_helpers import one_thread  # noqa: F401

pytestmark = pytest.mark.usefixtures("one_thread")


def _state(out, update):
    return load_checkpoint(out / "checkpoints" / f"update_{update:08d}.pt")


def _rows(path):
    with path.open() as f:
        return [(r["update"], r["split"], r["metric"], r["value"]) for r in csv.DictReader(f)]


def test_cli_trains_mts3_with_provenance_and_the_training_splits_normalisation(small_store, tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "tawm_models.train", "--model", "mts3", "--store", str(small_store), "--out", str(out),
           "--dt.fixed", "2.5ms", "--mts3.window", "3", "--mts3.sequence-windows", "3", "--mts3.latent-obs-dim", "4",
           "--mts3.obs-encoder-hidden", "16", "--mts3.abstract-encoder-hidden", "16", "--mts3.decoder-hidden", "16",
           "--mts3.control-hidden", "16", "--updates", "4", "--batch-size", "8", "--log-every", "2",
           "--checkpoint-every", "2", "--val-batches", "1", "--threads", "1", "--no-progress", *TINY_SPLIT_ARGS]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "trained mts3 on lever-pull-v3 (choice(2.5ms))" in done.stdout and "nll_open_loop" in done.stdout
    ckpt = load_checkpoint(out)
    ds = Dataset.load(small_store)
    assert ckpt["kind"] == "mts3" and ckpt["update"] == 4 and ckpt["dataset"]["fingerprint"] == ds.fingerprint
    assert ckpt["provenance"]["git_commit"] and "torch" in ckpt["provenance"]["versions"]
    info = ckpt["model"]
    assert "arch" not in info and info["train_dt"] == TRAIN_DT and info["mts3"]["window"] == 3 and info["params"] > 0
    # the normalisation is the training split's, at the training Δt, and travels in the weights
    train_eps = torch.tensor(ckpt["dataset"]["split"]["train"]).numpy()
    mean, std = training_normalisation(ds, 5, train_eps)
    model = ckpt["learner"]["model"]
    assert torch.allclose(model["obs_mean"], mean) and not torch.allclose(model["obs_mean"], torch.zeros(39))
    assert torch.allclose(model["obs_std"], torch.where(std < 1e-6, torch.ones_like(std), std))
    everything = training_normalisation(ds, 5, torch.arange(ds.n_episodes).numpy())[0]
    assert not torch.allclose(model["obs_mean"], everything)  # held-out episodes are not in it
    metrics = {(s, m) for _, s, m, _ in _rows(out / "metrics.csv")}
    assert {("train", "loss"), ("train", "dt_ms"), ("val", "nll_open_loop"), ("val", "rmse_open_loop")} <= metrics
    with pytest.raises(UserError, match="'mts3' checkpoint, not a TD-MPC2"):
        load_world_model(out, device="cpu")
    # the stored config rebuilds the run's, MTS3 options included
    assert train_config_from_dict(ckpt["config"]).mts3 == replace(mts3_cfg(small_store, out).mts3)


def test_resume_continues_the_same_mts3_run(small_store, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    train(mts3_cfg(small_store, a))
    train(mts3_cfg(small_store, b, updates=2))  # interrupted at a checkpoint ...
    train(mts3_cfg(small_store, b, updates=4, resume=True))  # ... and continued
    wa, wb = _state(a, 4)["learner"], _state(b, 4)["learner"]
    assert all(torch.equal(wa["model"][k], wb["model"][k]) for k in wa["model"])
    assert wa["steps"] == wb["steps"] == 4
    assert _rows(a / "metrics.csv") == _rows(b / "metrics.csv")
    with pytest.raises(UserError, match=r"other arguments \(mts3\)"):
        train(mts3_cfg(small_store, b, updates=6, resume=True, mts3=replace(mts3_cfg(small_store, b).mts3, window=4)))


def test_a_store_without_long_enough_sequences_is_refused_in_one_line(small_store, tmp_path):
    ds = Dataset.load(small_store)
    longest = longest_sequence(ds, 25)  # 12.5 ms
    assert 0 < longest < 400 and ds.sequence_mask(25, longest).any() and not ds.sequence_mask(25, longest + 1).any()
    cfg = mts3_cfg(small_store, tmp_path / "never", dt=replace(mts3_cfg(small_store, tmp_path).dt, fixed=0.0125),
                   mts3=replace(mts3_cfg(small_store, tmp_path).mts3, window=50, sequence_windows=8))
    with pytest.raises(UserError, match=r"no exact sequence of 400 steps .*--mts3.sequence-windows 8.* 12.5ms .*longest") as err:
        train(cfg)
    assert "\n" not in str(err.value) and not (tmp_path / "never").exists()


def test_bad_mts3_options_are_refused_by_the_parser(capsys):
    with pytest.raises(SystemExit) as exit_:
        tyro.cli(TrainConfig, args=["--model", "mts3", "--mts3.window", "0"])
    assert exit_.value.code == 2 and "window, latent_obs_dim and sequence_windows must" in capsys.readouterr().err


def test_mts3_keeps_the_checkpoint_with_the_lowest_held_out_open_loop_nll(small_store, tmp_path):
    out = tmp_path / "run"
    result = train(mts3_cfg(small_store, out, updates=8))
    val = {int(u): float(v) for u, split, m, v in _rows(out / "metrics.csv")
           if split == "val" and m == "nll_open_loop" and u != "0"}
    chosen = min(val, key=val.get)
    assert result["best"] == {"update": chosen, "metric": "nll_open_loop", "value": val[chosen]}
    assert load_checkpoint(out)["update"] == chosen
    short = replace(mts3_cfg(small_store, tmp_path / "short", updates=2).mts3, sequence_windows=2)
    assert train(mts3_cfg(small_store, tmp_path / "short", updates=2, mts3=short))["best"]["metric"] == "nll"
