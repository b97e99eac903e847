"""The offline trainer end to end: CLI, outputs and provenance, determinism, resume, bad input,
and the evidence of learning on held-out episodes."""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from tawm_data.common.errors import UserError
from tawm_data.resampling.resample import Dataset
from tawm_models.agent import TDMPC2Learner
from tawm_models.checkpoint import load_checkpoint, load_world_model
from tawm_models.config import DtConfig, LearnerConfig, ModelConfig, TrainConfig
from tawm_models.train import Run, dt_stages, train
from tawm_models.world_model import WorldModel
from tests.conftest import TINY_SPLIT, TINY_SPLIT_ARGS
from tests.tawm_models.wm_helpers import TINY, one_thread  # noqa: F401

pytestmark = pytest.mark.usefixtures("one_thread")

TINY_ARGS = ["--arch.enc-dim", "32", "--arch.mlp-dim", "32", "--arch.latent-dim", "16", "--arch.num-q", "2",
             *TINY_SPLIT_ARGS]


def _cfg(store: Path, out: Path, **kw) -> TrainConfig:
    base = dict(store=store, out=out, updates=8, batch_size=8, log_every=2, checkpoint_every=4, progress=False,
                threads=1, arch=TINY, **TINY_SPLIT)
    return TrainConfig(**{**base, **kw})


def _rows(path: Path) -> list[tuple]:
    with path.open() as f:
        return [(r["update"], r["split"], r["metric"], r["value"]) for r in csv.DictReader(f)]


def _weights(out: Path, update: int) -> torch.Tensor:
    state = load_checkpoint(out / "checkpoints" / f"update_{update:08d}.pt")["learner"]["model"]
    return torch.cat([v.flatten().float() for v in state.values()])


def test_cli_end_to_end(tiny_store, tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "tawm_models.train", "--store", str(tiny_store), "--out", str(out), "--updates", "6",
           "--batch-size", "8", "--log-every", "2", "--checkpoint-every", "3", "--threads", "1", "--no-progress",
           "--dt.low", "1ms", "--dt.high", "20ms", *TINY_ARGS]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "trained tawm on lever-pull-v3" in done.stdout
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["best.pt", "update_00000003.pt",
                                                                        "update_00000006.pt"]
    rows = _rows(out / "metrics.csv")
    assert {(u, s) for u, s, _, _ in rows} == {("0", "val"), ("2", "train"), ("4", "train"), ("6", "train"),
                                               ("3", "val"), ("6", "val")}
    train_metrics = {m for _, s, m, _ in rows if s == "train"}
    assert {"consistency", "reward", "value", "pi", "total", "grad_norm", "dt_ms"} <= train_metrics
    ckpt = load_checkpoint(out)
    ds = Dataset.load(tiny_store)
    assert ckpt["dataset"]["fingerprint"] == ds.fingerprint and ckpt["dataset"]["task"] == "lever-pull-v3"
    assert ckpt["config"]["dt"]["high"] == 0.02 and ckpt["update"] == 6
    assert {"torch", "numpy", "tawm"} <= ckpt["provenance"]["versions"].keys() and ckpt["provenance"]["git_commit"]
    assert ckpt["provenance"]["ln_mish"].split()[0] in ("fused", "eager")
    model, info = load_world_model(out / "checkpoints" / "update_00000006.pt", device="cpu")
    assert model.time_aware and info["model"]["arch"]["latent_dim"] == 16
    z = model.encode(torch.zeros(2, 39))
    assert model.dynamics(z, torch.zeros(2, 4), torch.full((2,), 0.01)).shape == (2, 16)
    # A checkpoint written before reward_input, tau and latent_norm existed loads as the model it
    # was (R(z, a), log10 τ, renorm), not as today's defaults with the wrong weights.
    old = load_checkpoint(out / "checkpoints" / "update_00000006.pt")
    arch = old["model"]["arch"]
    for key in ("reward_input", "tau", "latent_norm"):
        arch.pop(key)
    legacy = ModelConfig(**{**arch, "reward_input": "latent-action", "tau": "log10",
                            "latent_norm": "renorm"})
    old["learner"]["model"] = WorldModel(legacy, 39, 4, True).state_dict()
    torch.save(old, tmp_path / "old.pt")
    model, _ = load_world_model(tmp_path / "old.pt", device="cpu")
    assert (model.cfg.reward_input, model.cfg.tau, model.cfg.latent_norm) == ("latent-action", "log10", "renorm")


def test_bad_input_is_one_line_and_writes_nothing(tiny_store, tmp_path):
    out = tmp_path / "never"
    cmd = [sys.executable, "-m", "tawm_models.train", "--store", str(tiny_store), "--out", str(out), "--dt.low", "5"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "needs a unit" in done.stderr
    for kw, message in [
        (dict(store=tmp_path / "missing.zarr"), "python -m tawm_data.collect"),
        (dict(model="fixed", dt=DtConfig(fixed=0.0007)), "not a whole multiple"),
        (dict(model="fixed", dt=DtConfig(fixed=0.5)), "no exact sequences"),
        (dict(model="mts9"), "unknown --model"),
        (dict(dt=DtConfig(low=0.02, high=0.01)), "0 < low <= high"),
        (dict(device="tpu"), "unknown device"),
        (dict(resume=True), "does not exist"),
    ]:
        with pytest.raises(UserError, match=message):
            train(_cfg(kw.pop("store", tiny_store), out, **kw))
        assert not out.exists()


def test_existing_run_needs_resume_or_overwrite_with_the_same_arguments(tiny_store, tmp_path):
    out = tmp_path / "run"
    train(_cfg(tiny_store, out, updates=4))
    with pytest.raises(UserError, match="--resume"):
        train(_cfg(tiny_store, out, updates=4))
    with pytest.raises(UserError, match="other arguments \\(seed\\)"):
        train(_cfg(tiny_store, out, updates=6, seed=1, resume=True))
    train(_cfg(tiny_store, out, updates=4, overwrite=True))


def test_resume_refuses_a_store_recorded_again_at_the_same_path(tiny_store, small_store, tmp_path):
    store, out = tmp_path / "store.zarr", tmp_path / "run"
    shutil.copytree(tiny_store, store)
    train(_cfg(store, out, updates=4))
    shutil.rmtree(store)
    shutil.copytree(small_store, store)  # same path and arguments, other episodes
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    with pytest.raises(UserError, match="trained on another recording of .*--overwrite"):
        train(_cfg(store, out, updates=8, resume=True))
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before  # nothing written


def test_same_seed_same_bytes_and_resume_continues_the_same_run(tiny_store, tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    train(_cfg(tiny_store, a))
    train(_cfg(tiny_store, b))
    assert torch.equal(_weights(a, 8), _weights(b, 8))
    assert _rows(a / "metrics.csv") == _rows(b / "metrics.csv")
    train(_cfg(tiny_store, c, updates=4))  # interrupted at a checkpoint ...
    train(_cfg(tiny_store, c, updates=8, resume=True))  # ... and continued
    assert torch.equal(_weights(a, 8), _weights(c, 8))
    assert _rows(a / "metrics.csv") == _rows(c / "metrics.csv")
    other = tmp_path / "other"
    train(_cfg(tiny_store, other, seed=1))
    assert not torch.equal(_weights(a, 8), _weights(other, 8))


def test_fixed_model_trains_at_one_dt_and_time_aware_at_a_mixture(tiny_store, long_hold_store, tmp_path):
    # long holds: the tiny store's training episodes have no 3-step sequences at 25 ms
    train(_cfg(long_hold_store, tmp_path / "fixed", model="fixed", updates=2, log_every=1, checkpoint_every=2))
    dts = [float(v) for _, s, m, v in _rows(tmp_path / "fixed" / "metrics.csv") if m == "dt_ms"]
    assert dts == [pytest.approx(25.0)] * 2  # the default: TD-MPC2's 25 ms agent step
    model, info = load_world_model(tmp_path / "fixed", device="cpu")
    assert not model.time_aware and model.train_dt == 0.025 and info["kind"] == "fixed"
    run = Run(_cfg(tiny_store, tmp_path / "x", batch_size=256))
    dt = run.sampler_at(0).sample().dt
    assert dt.min() < 0.004 and dt.max() > 0.02  # log-uniform over [1, 50] ms


def test_curriculum_raises_the_upper_end_at_its_milestones(tiny_store, tmp_path):
    cfg = _cfg(tiny_store, tmp_path / "cur", dt=DtConfig(sampler="curriculum", curriculum_updates=[3, 5],
                                                         curriculum_high=[0.005, 0.01], high=0.05))
    stages = dt_stages(cfg, time_aware=True)
    assert [(s, d.high) for s, d in stages] == [(0, 0.005), (3, 0.01), (5, 0.05)]
    assert dt_stages(cfg, time_aware=False)[0][1].values == (0.025,)
    run = Run(replace(cfg, batch_size=512))
    highs = [float(run.sampler_at(u).sample().dt.max()) for u in (0, 2, 3, 4, 5, 100)]
    assert highs[0] <= 0.005 and highs[1] <= 0.005 and 0.005 < highs[2] <= 0.01 and highs[5] > 0.01


# -- evidence of learning ---------------------------------------------------------------------
# Measured (300 updates, batch 64, widths 128/64, seeds 0-2, small_store, held-out episode):
# consistency x0.018-0.047 of its initial value, consistency_vs_spread 0.03-0.08 (untrained 9-17),
# reward CE x0.41-0.53, reward R² 0.58-0.65 (untrained about -1.1). Controls: lr = 0 leaves every
# loss unchanged; with rewards shuffled across the batch reward CE still falls (to x0.45, the
# marginal) but R² stays at -0.08 to -0.02, so the R² threshold is one only real learning passes.
# The thresholds were measured on an 80/10/10 split of small_store (its held-out episodes), with the
# paper's step (log10 τ, renorm), whose untrained dynamics are far from the targets. The default exp
# step starts as a latent hold, already near them at small Δt (initial consistency 5.6e-5 against
# 3.5e-5 after training): for it the test asks that training still cuts the consistency.
WIDTHS = dict(enc_dim=128, mlp_dim=128, latent_dim=64)
LEARN = dict(updates=300, batch_size=64, log_every=100, checkpoint_every=300, split_fractions=(0.8, 0.1, 0.1),
             arch=ModelConfig(**WIDTHS, tau="log10", latent_norm="renorm"))


def _learn(store: Path, out: Path, **kw) -> tuple[dict, dict]:
    result = train(_cfg(store, out, **{**LEARN, **kw}))
    return result["first_val"], result["val"]


def _learned(first: dict, last: dict) -> bool:
    return (last["consistency"] <= 0.15 * first["consistency"] and last["consistency_vs_spread"] <= 0.2
            and last["reward"] <= 0.75 * first["reward"] and last["reward_r2"] >= 0.4)


def test_training_cuts_held_out_consistency_and_reward_losses(small_store, tmp_path):
    first, last = _learn(small_store, tmp_path / "learn")
    assert _learned(first, last), (first, last)


def test_the_default_step_starts_near_the_targets_and_training_still_cuts_its_losses(small_store, tmp_path):
    first, last = _learn(small_store, tmp_path / "default", arch=ModelConfig(**WIDTHS))
    paper, _ = _learn(small_store, tmp_path / "paper", updates=1, checkpoint_every=1)
    assert first["consistency"] < 0.05 * paper["consistency"]  # a latent hold at init
    assert last["consistency"] < 0.8 * first["consistency"] and last["reward_r2"] >= 0.4, (first, last)


def test_learning_thresholds_fail_without_learning(small_store, tmp_path, monkeypatch):
    first, last = _learn(small_store, tmp_path / "lr0", updates=100, checkpoint_every=100,
                         learner=LearnerConfig(lr=0.0))
    assert not _learned(first, last) and last["consistency"] == first["consistency"]
    update = TDMPC2Learner.update

    def shuffled(self, batch):  # rewards no longer belong to their transitions
        batch.reward = batch.reward[:, torch.randperm(batch.reward.shape[1])]
        return update(self, batch)

    monkeypatch.setattr(TDMPC2Learner, "update", shuffled)
    first, last = _learn(small_store, tmp_path / "shuffled")
    assert last["reward"] <= 0.75 * first["reward"]  # the marginal is learned ...
    assert last["reward_r2"] < 0.4 and not _learned(first, last)  # ... but not the reward


def test_checkpoint_policy_acts_in_the_action_box(tiny_store, tmp_path):
    from tawm_models.policy import CheckpointPolicy

    train(_cfg(tiny_store, tmp_path / "run", updates=2, checkpoint_every=2))
    policy = CheckpointPolicy(tmp_path / "run", seed=1)
    obs = Dataset.load(tiny_store).obs_at(torch.arange(3).numpy(), 25)
    actions = [policy.act(o, 0.0125) for o in obs]
    assert all(a.shape == (4,) and abs(a).max() <= 1 for a in actions)
    assert policy.needs_obs and not torch.equal(torch.tensor(policy.act(obs[0], 0.001)), torch.tensor(policy.act(obs[0], 0.05)))


def test_resume_before_the_first_checkpoint_starts_again(tiny_store, tmp_path):
    out = tmp_path / "run"
    train(_cfg(tiny_store, out, updates=2, checkpoint_every=2))
    for p in (out / "checkpoints").iterdir():
        p.unlink()  # as if killed before its first checkpoint
    train(_cfg(tiny_store, out, updates=2, checkpoint_every=2, resume=True))
    assert (out / "checkpoints" / "update_00000002.pt").exists()


def _val(rows: list[tuple], metric: str) -> dict[int, float]:
    return {int(u): float(v) for u, split, m, v in rows if split == "val" and m == metric and u != "0"}


def test_the_checkpoint_with_the_lowest_held_out_loss_is_selected_and_loaded(tiny_store, tmp_path):
    out = tmp_path / "run"
    result = train(_cfg(tiny_store, out, updates=12, checkpoint_every=2, val_batches=1))
    val = _val(_rows(out / "metrics.csv"), "model_loss")
    chosen = min(val, key=val.get)
    assert result["best"] == {"update": chosen, "metric": "model_loss", "value": val[chosen]}
    assert load_checkpoint(out)["update"] == chosen  # a run folder stands for its selected checkpoint
    assert torch.equal(_weights(out, chosen), torch.cat([v.flatten().float() for v in load_checkpoint(
        out / "checkpoints" / "best.pt")["learner"]["model"].values()]))
    resumed = train(_cfg(tiny_store, out, updates=16, checkpoint_every=2, val_batches=1, resume=True))
    val = _val(_rows(out / "metrics.csv"), "model_loss")
    assert resumed["best"]["update"] == min(val, key=val.get) == load_checkpoint(out)["update"]
    other = train(_cfg(tiny_store, tmp_path / "by-consistency", updates=12, checkpoint_every=2, val_batches=1,
                       select_by="consistency"))
    assert other["best"]["metric"] == "consistency"


def test_split_and_selection_refusals_write_nothing(small_store, tmp_path):
    out = tmp_path / "never"
    for kw, message in [
        (dict(select_by="nope"), "--select-by 'nope' is not a validation metric"),
        (dict(min_val_episodes=5), "fewer than 5"),
        (dict(split_fractions=(1.0, 0.0, 0.0)), "--episodes N"),
        (dict(every_kind=True), "behaviour 'random' has 1 episode"),
        (dict(train_episodes=999), "--train-episodes 999 is outside"),
    ]:
        with pytest.raises(UserError, match=message):
            train(_cfg(small_store, out, **{"val_batches": 1, **kw}))
        assert not out.exists()


def test_train_episodes_is_a_stratified_subset_of_the_training_split(small_store, tmp_path):
    full = Run(_cfg(small_store, tmp_path / "a"))
    part = Run(_cfg(small_store, tmp_path / "b", train_episodes=4))
    assert len(part.train_episodes) == 4 and set(part.train_episodes) <= set(full.split.train)
    kinds = full.ds.kinds()
    share = {k: (kinds[full.split.train] == k).mean() * 4 for k in set(kinds[full.split.train])}
    assert all(abs((kinds[part.train_episodes] == k).sum() - q) < 1 for k, q in share.items())
    assert np.isin(part.samplers[0].sample().episode, part.train_episodes).all()
    assert part.dataset_info()["trained_on"] == part.train_episodes.tolist()
