"""MTS3 in the prediction-error evaluation: 2·H context, m applications per Δt-step with the action
held, flagged non-divisible Δt, every predictor scored on the starts MTS3 can score, and any model
that predicts observations scored through the one interface's rollout."""

from pathlib import Path

import numpy as np
import pytest
import torch

from evaluate.prediction_error import cli as prediction_error
from evaluate.prediction_error.cli import PredictionErrorConfig, evaluate
from evaluate.prediction_error.decoding import DecodingPredictor
from evaluate.prediction_error.models import load_models
from evaluate.prediction_error.references import sequence_rows
from tawm_data.resampling.resample import Dataset
from tawm_models.checkpoint import load_checkpoint
from tawm_models.loaded import LoadedModel, Period, Prediction
from tests.tawm_models.mts3_helpers import mts3_cfg

H, K_TRAIN = 3, 5  # the tiny run's window; 2.5 ms at h = 0.5 ms


@pytest.fixture(scope="module")
def ds(small_store):
    return Dataset.load(small_store)


@pytest.fixture(scope="module")
def run(small_store, tmp_path_factory):
    from tawm_models.train import train

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("mts3") / "mts3-run"
    train(mts3_cfg(small_store, out, updates=2))
    torch.set_num_threads(before)
    return out


@pytest.fixture
def pred(run, ds):
    (p,) = load_models([run], ds, "cpu")
    p.fit(ds, np.arange(ds.n_episodes), [K_TRAIN])
    return p


def test_load_models_dispatches_mts3_checkpoints(pred):
    assert isinstance(pred, DecodingPredictor) and pred.kind == "mts3" and pred.name == "mts3-run"
    assert pred.model.context_steps(0.005) == 2 * H and pred.train_dt == pytest.approx(0.0025)


@pytest.mark.parametrize(("k", "m", "flag"), [(5, 1, False), (10, 2, False), (20, 4, False), (13, 3, True), (3, 1, True)])
def test_each_dt_step_is_m_applications_with_the_recorded_action_held(pred, ds, monkeypatch, k, m, flag):
    calls = []
    predict = pred.model.learner.predict

    def spy(obs_context, actions_context, actions_future):
        calls.append((obs_context, actions_context, actions_future))
        return predict(obs_context, actions_context, actions_future)

    monkeypatch.setattr(pred.model.learner, "predict", spy)
    horizon, period = 3, Period(k, ds.physics_dt)
    ok = ds.sequence_mask(k, horizon) & pred.context_mask(ds, period, horizon)
    start = np.flatnonzero(ok)[::97][:6]
    modes = pred.modes(period)
    pred.mode = modes[0][0]
    roll = pred.rollout(ds, start, period, horizon)
    (obs_ctx, act_ctx, act_fut), = calls
    assert obs_ctx.shape == (2 * H, len(start), 39) and act_ctx.shape == (2 * H - 1, len(start), 4)
    assert act_fut.shape[0] == horizon * m  # m MTS3 steps per Δt-step
    rows = sequence_rows(start, k, horizon)
    expected = np.repeat(ds.action[rows[:-1]], m, axis=0)  # each step's recorded action, held m times
    assert torch.equal(act_fut, torch.from_numpy(expected))
    ctx_rows = start[None] + K_TRAIN * np.arange(1 - 2 * H, 1)[:, None]  # at the training Δt, ending at the start
    assert torch.equal(obs_ctx, torch.from_numpy(ds.obs_at(ctx_rows, K_TRAIN)))
    assert roll.frames.shape == (horizon + 1, len(start), 18) and np.isfinite(roll.frames).all()
    assert np.array_equal(roll.frames[0], ds.frame[start])
    full, _ = predict(obs_ctx, act_ctx, act_fut)
    assert np.allclose(roll.frames[1:], full[m - 1 :: m, :, :18].double().numpy())  # after every m-th step
    assert len(modes) == 1 and (modes[0][0].name == "") == (m == 1 and not flag)
    assert ("not a whole number" in modes[0][1]) == flag and (m == 1 or f"applied {m}x" in modes[0][1])


def test_context_mask_is_exactly_the_starts_with_an_exact_context(pred, ds):
    mask = pred.context_mask(ds, Period(10, ds.physics_dt), 3)
    rng = np.random.default_rng(0)
    rows = rng.integers(0, len(ds.rem), 3000)
    for r in rows:
        ctx = r - K_TRAIN * np.arange(2 * H - 1, 0, -1)  # the context's rows before the start
        exact = ctx[0] >= 0 and all(ds.rem[c] >= K_TRAIN for c in ctx) and \
            (ds.episode_of_row[ctx] == ds.episode_of_row[r]).all()
        assert mask[r] == exact
    assert not mask[ds.starts].any()  # an episode's first row has no history
    with pytest.raises(ValueError, match="context"):
        pred.rollout(ds, ds.starts[:2], Period(K_TRAIN, ds.physics_dt), 2)


def test_every_predictor_is_scored_on_the_starts_mts3_can_score(small_store, run, ds, tmp_path, monkeypatch):
    sampled = []
    sample = prediction_error.sample_starts

    def spy(*args, **kwargs):
        sampled.append((args[1], out := sample(*args, **kwargs)))
        return out

    monkeypatch.setattr(prediction_error, "sample_starts", spy)
    cfg = PredictionErrorConfig(store=small_store, models=[run], dt_grid=["5ms"], horizon=4, samples=64, out=tmp_path,
                                references=["hold", "linear"], physical_horizons=[])
    df = evaluate(cfg)
    assert sorted(k for k, _ in sampled) == [K_TRAIN, 10]  # MTS3's training Δt (2.5 ms) joined the grid
    (start,) = [s for k, s in sampled if k == 10]
    k, test = 10, np.array(load_checkpoint(run)["dataset"]["split"]["test"])
    mask = load_models([run], ds, "cpu")[0].context_mask(ds, Period(k, ds.physics_dt), 4)
    assert mask[start].all() and len(start) == 64
    unrestricted = ds.sequence_mask(k, 4, test)
    assert (unrestricted & ~mask).any()  # without the restriction some starts would lack a context
    first = df[(df.horizon == 1) & (df.group == "overall") & (df.metric == "frame_rmse")]
    assert set(first.model) == {"hold", "linear", "mts3-run"} and (first.n == first.n.iloc[0]).all()
    at5 = df[(df.model == "mts3-run") & (df.dt_ms.round(6) == 5)]
    assert set(at5["mode"]) == {"adjusted"} and at5.metric.isin(
        ["frame_rmse", "frame_skill_hold"]).all()


def test_the_summary_shows_mts3s_readout_as_not_applicable(small_store, run, tmp_path):
    from evaluate.prediction_error.summary import markdown_summary

    cfg = PredictionErrorConfig(store=small_store, models=[run], dt_grid=["2.5ms"], horizon=2, samples=16,
                                out=tmp_path, references=["hold"], physical_horizons=[])
    text = markdown_summary(evaluate(cfg), [])
    readout = text[text.index("## Readout error"):]
    (line,) = [ln for ln in readout.splitlines() if ln.startswith("| mts3-run")]
    assert "n/a" in line and "0 by construction" in line


class _Drift(LoadedModel):
    """A model of no known kind whose rollout predicts observations: the start plus each step's
    summed actions (and the context's last action), so every input is visible in its output."""

    kind, latent = "drift", False

    def __init__(self):
        super().__init__(Path("runs/drift"), {"dataset": {"split": {"test": [0]}}}, 0.0025, torch.device("cpu"))

    def context_steps(self, dt):
        return 4

    def rollout(self, context, actions, dt, mode, context_actions=None):
        steps = torch.cumsum(actions.sum(-1, keepdim=True), 0) + context_actions[-1].sum(-1, keepdim=True)
        return Prediction(torch.cat([context[-1:], context[-1] + steps * mode.applications]))


def test_any_model_that_predicts_observations_is_scored_by_its_rollout_alone(ds):
    pred = DecodingPredictor(Path("runs/drift"), _Drift())
    period, horizon = Period(10, ds.physics_dt), 3
    start = np.flatnonzero(ds.sequence_mask(10, horizon) & pred.context_mask(ds, period, horizon))[::53][:5]
    (mode, note), = pred.modes(period)
    assert "context 4 steps" in note
    pred.mode = mode
    roll = pred.rollout(ds, start, period, horizon)
    rows, ctx_last_action = sequence_rows(start, 10, horizon), ds.action[start - K_TRAIN]
    drift = np.cumsum(ds.action[rows[:-1]].sum(-1), 0) + ctx_last_action.sum(-1)
    expected = ds.obs_at(start, K_TRAIN)[None, :, :18] + drift[..., None] * mode.applications
    assert np.array_equal(roll.frames[0], ds.frame[start])
    assert np.allclose(roll.frames[1:], expected.astype(np.float32), atol=1e-5)
