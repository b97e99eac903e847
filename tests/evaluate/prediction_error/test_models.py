"""Model checkpoints in the prediction-error evaluation: adjusted mode, readout, refusals."""

import numpy as np
import pytest
import torch

from evaluate.prediction_error.cli import PredictionErrorConfig, evaluate
from evaluate.prediction_error.models import LatentModelPredictor, fit_readout, load_models
from tawm_data.common.errors import UserError
from tawm_data.resampling.resample import Dataset
from tests.conftest import TINY_SPLIT


class CountingModel:
    """A fixed-Δt 'world model' that counts its dynamics applications."""

    kind, time_aware, train_dt = "fixed", False, 0.005

    def __init__(self):
        self.calls = 0

    def encode(self, obs):
        return obs[:, :18].clone()

    def dynamics(self, z, a, dt):
        assert dt is None
        self.calls += 1
        return z

    def predict_reward(self, z, a, dt, next_z=None):
        return torch.zeros(len(z))


@pytest.fixture(scope="module")
def ds(small_store):
    return Dataset.load(small_store)


def _predictor(model):
    ckpt = {"dataset": {"split": {"test": [0]}}}
    pred = LatentModelPredictor(__import__("pathlib").Path("runs/x"), ckpt, model, torch.device("cpu"), anchor="none")
    pred._h = 0.0005
    pred.readout = lambda z: z.double()
    return pred


@pytest.mark.parametrize(("dt_ms", "mode", "expected_calls"), [(5, "", 1), (20, "adjusted", 4), (20, "direct", 1),
                                                               (12.5, "adjusted", 2), (2.5, "adjusted", 1)])
def test_adjusted_mode_applies_the_model_round_dt_over_train_dt_times(ds, dt_ms, mode, expected_calls):
    model = CountingModel()
    pred = _predictor(model)
    k = round(dt_ms / 0.5)
    modes = dict(pred.modes(k))
    assert set(modes) == ({""} if dt_ms == 5 else {"direct", "adjusted"})
    if dt_ms in (12.5, 2.5):
        assert "not a whole number" in modes["adjusted"]
    pred.mode = mode
    start = np.flatnonzero(ds.sequence_mask(k, 3))[:5]
    pred.rollout(ds, start, k, 3)
    assert model.calls == 3 * expected_calls


@pytest.mark.parametrize(("dt_ms", "expected_calls"), [(12.5, 3), (7.5, 2), (20, 4), (2.5, 1)])
def test_the_authors_ceil_rule_in_the_adjusted_mode(ds, dt_ms, expected_calls):
    model = CountingModel()
    pred = _predictor(model)
    pred.adjust, pred.mode = "ceil", "adjusted"
    k = round(dt_ms / 0.5)
    assert f"applied {expected_calls}x" in dict(pred.modes(k))["adjusted"]
    start = np.flatnonzero(ds.sequence_mask(k, 3))[:5]
    pred.rollout(ds, start, k, 3)
    assert model.calls == 3 * expected_calls


def test_the_start_anchor_turns_a_latent_that_does_not_move_into_hold(ds):
    model = CountingModel()  # its dynamics leave z where it is
    pred = _predictor(model)
    pred.readout = lambda z: 2.0 * z.double() + 3.0  # wrong at every frame
    k = 10
    start = np.flatnonzero(ds.sequence_mask(k, 3))[:7]
    plain = pred.rollout(ds, start, k, 3)
    assert np.abs(plain.frames[0] - ds.frame[start]).max() > 1.0
    pred.anchor = "start"
    anchored = pred.rollout(ds, start, k, 3)
    hold = np.broadcast_to(ds.frame[start].astype(np.float64), anchored.frames.shape)
    np.testing.assert_allclose(anchored.frames, hold, atol=1e-12)
    # the floor is read the same way: exact at horizon 0, the readout's change after it
    np.testing.assert_allclose(anchored.readout_truth[0], ds.frame[start], atol=1e-12)
    np.testing.assert_allclose(anchored.readout_truth - anchored.readout_truth[0], plain.readout_truth - plain.readout_truth[0],
                               atol=1e-9)


def test_an_unknown_readout_anchor_is_refused():
    with pytest.raises(UserError, match="readout-anchor"):
        LatentModelPredictor(__import__("pathlib").Path("runs/x"), {"dataset": {"split": {"test": [0]}}}, CountingModel(),
                             torch.device("cpu"), anchor="end")


def test_linear_readout_recovers_a_linear_map():
    g = torch.Generator().manual_seed(0)
    z = torch.rand(2000, 32, generator=g)
    w = torch.randn(32, 18, generator=g)
    readout = fit_readout("linear", z, z @ w + 0.5)
    assert torch.allclose(readout(z).float(), z @ w + 0.5, atol=1e-2)
    with pytest.raises(UserError, match="unknown --readout"):
        fit_readout("cubic", z, z @ w)


@pytest.fixture(scope="module")
def tiny_models(small_store, tmp_path_factory):
    from tawm_models.config import LearnerConfig, ModelConfig, TrainConfig
    from tawm_models.train import train

    out = tmp_path_factory.mktemp("runs")
    arch = ModelConfig(enc_dim=64, mlp_dim=64, latent_dim=64, num_q=2)
    for kind in ("tawm", "fixed"):
        train(TrainConfig(model=kind, store=small_store, out=out / kind, updates=20, batch_size=32,
                          checkpoint_every=20, val_batches=1, progress=False, threads=1, arch=arch, **TINY_SPLIT,
                          learner=LearnerConfig(horizon=2)))
    return out


def test_models_are_scored_beside_the_references(small_store, tiny_models, ds, tmp_path):
    test = ds.split().test
    ms = next(m for m in (12.5, 10, 5, 2.5, 1) if ds.sequence_mask(round(m / 0.5), 10, test).any())
    cfg = PredictionErrorConfig(store=small_store, models=[tiny_models / "tawm", tiny_models / "fixed"],
                                dt_grid=[f"{ms}ms"], samples=32, out=tmp_path, references=["hold"])
    df = evaluate(cfg)
    assert {"tawm", "fixed", "hold"} <= set(df.model)
    model_rows = df[df.kind != "reference"]
    assert {"frame_rmse", "reward_rmse", "latent_rmse"} <= set(model_rows.metric)
    assert np.isfinite(model_rows.value).all()
    if ms != 12.5:
        assert set(df[df.model == "fixed"]["mode"]) == {"direct", "adjusted"}


def test_a_checkpoint_of_another_task_is_refused(tiny_models, tmp_path):
    from tests.conftest import record_store

    other = Dataset.load(record_store(tmp_path / "o.zarr", task="reach-v3", episodes=2, length=0.2))
    with pytest.raises(UserError, match="trained on lever-pull-v3.*store of its own task"):
        load_models([tiny_models / "tawm"], other, "cpu")


def test_training_dt_joins_the_grid_and_latent_outputs_are_in_table_and_summary(small_store, tiny_models, ds, tmp_path):
    from evaluate.prediction_error.summary import markdown_summary, train_dts_ms

    cfg = PredictionErrorConfig(store=small_store, models=[tiny_models / "fixed"], dt_grid=["5ms"], horizon=2,
                                samples=16, out=tmp_path, references=["hold", "constant-velocity"],
                                physical_horizons=["50ms"])
    df = evaluate(cfg)
    (train_ms,) = train_dts_ms(df)
    assert train_ms != 5 and train_ms in set(df.dt_ms.round(6))  # the fixed model's own Δt, not asked for
    fixed = df[df.model == "fixed"]
    assert {"frame_rmse_dynamics", "readout_rmse", "latent_hold_rmse", "latent_cv_rmse", "latent_skill_hold",
            "frame_skill_hold", "frame_skill_cv", "readout_train_rmse", "readout_heldout_rmse"} <= set(fixed.metric)
    h0 = fixed[(fixed.horizon == 0) & (fixed.metric == "frame_rmse")]
    floor = fixed[(fixed.horizon == 0) & (fixed.metric == "readout_rmse")]
    assert np.allclose(h0.value.to_numpy(), floor.value.to_numpy())  # at H = 0 the frame error is the readout's
    assert (h0.value == 0).all()  # ... and 0 with the default anchor, which reads frames relative to the start
    assert (fixed[(fixed.horizon == 0) & (fixed.metric == "frame_rmse_dynamics")].value == 0).all()
    assert set(df[df.metric == "frame_rmse"].horizon_ms.round(6)) >= {50.0}
    text = markdown_summary(df, [50.0])
    assert f"{train_ms:g}*" in text and "## 50 ms ahead" in text and "| fixed " in text[text.index("## Readout error"):]


def test_mlp_readout_is_no_worse_than_linear_on_held_out_data(monkeypatch):
    from evaluate.prediction_error import models

    monkeypatch.setattr(models, "READOUT_MAX_STEPS", 300)  # the budget of the test, not of the readout
    g = torch.Generator().manual_seed(0)
    z = torch.rand(3000, 16, generator=g)
    w = torch.randn(16, 18, generator=g) / 2
    y = torch.tanh(z @ w) ** 2 + 0.05 * torch.randn(3000, 18, generator=g)  # not linear in z
    fit, check = (z[:2400], y[:2400]), (z[2400:], y[2400:])
    _, lin = fit_readout("linear", *fit, check=check)
    _, mlp = fit_readout("mlp", *fit, check=check)
    assert mlp["heldout"] <= lin["heldout"] and mlp["heldout"] < 0.8 * lin["heldout"]
    assert lin["train"] > 0 and mlp["train"] > 0


def test_a_checkpoint_of_another_store_of_its_task_is_refused_unless_allowed(tiny_models, tmp_path):
    from tests.conftest import record_store

    path = record_store(tmp_path / "o.zarr", episodes=12, length=0.3, seed=9)  # same task, other seed
    with pytest.raises(UserError, match="was trained on .*lever-pull-small.zarr.*--allow-other-store"):
        load_models([tiny_models / "tawm"], Dataset.load(path), "cpu")
    cfg = PredictionErrorConfig(store=path, models=[tiny_models / "tawm"], dt_grid=["2.5ms"], horizon=2, samples=8,
                                out=tmp_path / "out", references=["hold"], allow_other_store=True)
    df = evaluate(cfg)
    notes = set(df[df.model == "tawm"].note)
    assert notes and all("scored on another store" in n for n in notes)
    assert df.attrs["other_store"]["tawm"].startswith("scored on another store")
    import json

    from evaluate.prediction_error.cli import write_outputs

    record = json.loads(write_outputs(df, cfg)["provenance"].read_text())
    assert record["other_store"]["tawm"] == df.attrs["other_store"]["tawm"] and record["config"]["allow_other_store"]
