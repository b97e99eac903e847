"""The one model interface (tawm_models.loaded): the whole-multiple test's one tolerance, the
direct/adjusted rule against the code it replaced, and each kind loaded, stepped and rolled out as before."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from tawm_data.common.errors import UserError
from tawm_models.loaded import (
    Mode,
    Period,
    adjusted_steps,
    divides,
    fixed_modes,
    load,
    whole_multiple,
)
from tawm_models.planner_models import WorldModelPlanning

H = 0.0005
TRAIN_DTS = (0.0025, 0.005, 0.0125, 0.025)
train_dt = st.floats(1e-4, 1.0)


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 10_000), train_dt)
def test_every_whole_multiple_of_the_training_dt_is_one(k, dt):
    assert whole_multiple(k * dt, dt) == k and divides(k * dt, dt)


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 400), st.integers(1, 50))
def test_a_period_of_j_times_the_training_stride_is_j_applications(j, k_train):
    assert whole_multiple(Period(j * k_train, H), Period(k_train, H).seconds) == j


@settings(max_examples=300, deadline=None)
@given(train_dt, st.floats(1e-7, 0.45), st.sampled_from((1, -1)))
def test_a_training_dt_off_by_a_relative_epsilon_is_not_a_multiple(dt, eps, sign):
    assert not divides(dt * (1 + sign * eps), dt) and whole_multiple(dt * (1 + sign * eps), dt) == 0


def _old_fixed_modes(k: int, h: float, train: float, rule: str) -> list[tuple[str, int, bool]]:
    """The rule as evaluate.prediction_error.models wrote it before (name, applications, exact)."""
    dt = k * h
    if abs(dt - train) < 1e-9:
        return [("", 1, True)]
    ratio = dt / train
    reps = max(1, round(ratio)) if rule == "round" else max(1, math.ceil(ratio - 1e-9))
    exact = abs(ratio - round(ratio)) < 1e-9 and ratio >= 1
    return [("direct", 1, exact), ("adjusted", reps, exact)]


def _old_mts3_modes(k: int, h: float, train: float) -> list[tuple[str, int, bool]]:
    """The rule as evaluate.prediction_error.mts3 wrote it before."""
    ratio = k * h / train
    m = max(1, round(ratio))
    exact = abs(ratio - m) < 1e-9 * max(ratio, 1.0)
    return [("", 1, True)] if m == 1 and exact else [("adjusted", m, exact)]


def _tuples(modes: list[Mode]) -> list[tuple[str, int, bool]]:
    return [(m.name, m.applications, m.exact) for m in modes]


@pytest.mark.parametrize("train", TRAIN_DTS)
def test_the_modes_rule_is_the_one_it_replaced_on_every_stride(train):
    for k in range(1, 401):
        period = Period(k, H)
        for rule in ("round", "ceil"):
            assert _tuples(fixed_modes(period, train, rule)) == _old_fixed_modes(k, H, train, rule), (k, rule)
        assert _tuples(fixed_modes(period, train, direct=False)) == _old_mts3_modes(k, H, train), k


def test_an_unknown_rule_is_refused():
    with pytest.raises(UserError, match="unknown adjusted-mode rule 'floor'"):
        adjusted_steps(0.05, 0.025, "floor")


def test_a_period_carries_its_seconds_and_refuses_what_h_does_not_divide():
    assert Period.of(0.005, H) == Period(10, H) and Period(10, H).seconds == 10 * H
    with pytest.raises(UserError, match="not a whole multiple"):
        Period.of(0.00075, H)


@pytest.fixture(scope="module")
def runs(small_store, tmp_path_factory, one_thread):
    from tawm_models.config import LearnerConfig, ModelConfig, TrainConfig
    from tawm_models.train import train
    from tests.conftest import TINY_SPLIT
    from tests.tawm_models.mts3_helpers import mts3_cfg

    out = tmp_path_factory.mktemp("loaded")
    arch = ModelConfig(enc_dim=32, mlp_dim=32, latent_dim=16, num_q=2)
    for kind in ("tawm", "fixed"):
        train(TrainConfig(model=kind, store=small_store, out=out / kind, updates=2, batch_size=16, checkpoint_every=2,
                          val_batches=1, progress=False, threads=1, arch=arch, **TINY_SPLIT,
                          learner=LearnerConfig(horizon=2)))
    train(mts3_cfg(small_store, out / "mts3", updates=2))
    return out


def _za(model, n=5):
    torch.manual_seed(0)
    return model.encode(torch.randn(n, 39)), torch.rand(n, 4) * 2 - 1


@pytest.mark.parametrize("rule", ["round", "ceil"])
def test_a_fixed_checkpoint_steps_as_the_planner_does(runs, rule):
    loaded = load(runs / "fixed", "cpu", rule)
    train = loaded.train_dt
    assert loaded.kind == "fixed" and loaded.latent and loaded.context_steps(train) == 1
    assert loaded.modes(Period.of(train, H)) == [Mode()]
    z, a = _za(loaded)
    for dt in (2 * train, 1.5 * train, 0.5 * train):
        planner = WorldModelPlanning(loaded.model, "adjusted", adjust=rule)
        direct, adjusted = loaded.modes(dt)
        assert adjusted.applications == planner.steps(dt) and adjusted.exact == (planner.note(dt) == "")
        with torch.no_grad():
            assert torch.equal(loaded.step(z, a, dt, adjusted)[0], planner.dynamics(z, a, dt))
            assert torch.equal(loaded.step(z, a, dt, direct)[0], loaded.model.dynamics(z, a, None))


def test_a_time_aware_checkpoint_has_its_own_mode_and_takes_dt(runs):
    from tawm_models.checkpoint import load_checkpoint

    loaded = load(runs / "tawm", "cpu")
    assert loaded.kind == "tawm" and loaded.train_dt is None and loaded.modes(0.013) == [Mode()]
    assert list(loaded.split.test) == load_checkpoint(runs / "tawm")["dataset"]["split"]["test"]
    z, a = _za(loaded)
    dt = torch.full((len(z),), 0.01)
    z1, r = loaded.step(z, a, Period(20, H), Mode())
    with torch.no_grad():
        assert torch.equal(z1, loaded.model.dynamics(z, a, dt))
        assert torch.equal(r, loaded.model.predict_reward(z, a, dt, z1))


@pytest.mark.parametrize(("kind", "rule"), [("fixed", "round"), ("fixed", "ceil"), ("tawm", "round")])
def test_a_world_models_rollout_is_its_encode_then_a_step_per_action(runs, kind, rule):
    loaded, fixed = load(runs / kind, "cpu", rule), load(runs / "fixed", "cpu")
    gen = torch.Generator().manual_seed(1)
    context, actions = torch.randn(1, 5, 39, generator=gen), torch.rand(4, 5, 4, generator=gen) * 2 - 1
    dt = 2 * fixed.train_dt  # the fixed run's direct and adjusted modes differ here
    for mode in loaded.modes(dt):
        pred = loaded.rollout(context, actions, dt, mode)
        z = loaded.encode(context[0])
        assert pred.states.shape == (5, 5, z.shape[-1]) and torch.equal(pred.states[0], z)
        for i, a in enumerate(actions):
            z, r = loaded.step(z, a, dt, mode)
            assert torch.equal(pred.states[i + 1], z) and torch.equal(pred.reward[i], r.reshape(-1))
    direct, adjusted = fixed.modes(dt)
    assert not torch.equal(fixed.rollout(context, actions, dt, direct).states,
                           fixed.rollout(context, actions, dt, adjusted).states)


@pytest.mark.parametrize("m", [1, 2, 3])
def test_an_mts3_checkpoint_rolls_out_after_its_context_with_each_action_held(runs, m):
    loaded = load(runs / "mts3", "cpu")
    train, window = loaded.train_dt, loaded.learner.cfg.window
    assert loaded.kind == "mts3" and not loaded.latent and loaded.context_steps(m * train) == 2 * window
    (mode,) = loaded.modes(m * train)
    assert mode.applications == adjusted_steps(m * train, train) == m and mode.name == ("" if m == 1 else "adjusted")
    c, b, f = 2 * window, 3, 4
    gen = torch.Generator().manual_seed(0)
    obs, act_ctx = torch.randn(c, b, 39, generator=gen), torch.rand(c - 1, b, 4, generator=gen)
    actions = torch.rand(f, b, 4, generator=gen)
    full, _ = loaded.learner.predict(obs, act_ctx, actions.repeat_interleave(m, dim=0))
    pred = loaded.rollout(obs, actions, m * train, mode, act_ctx)
    assert pred.states.shape == (f + 1, b, 39) and pred.reward is None
    assert torch.equal(pred.states[0], obs[-1]) and torch.equal(pred.states[1:], full[m - 1 :: m])
    other = loaded.rollout(obs, actions.flip(0), m * train, mode, act_ctx).states
    assert not torch.equal(other[1:], pred.states[1:])  # the actions reach the prediction
    with pytest.raises(ValueError, match="C-1 context actions"):
        loaded.rollout(obs, actions, m * train, mode)
    with pytest.raises(NotImplementedError, match="use rollout"):
        loaded.step(obs[0], actions[0], m * train, mode)
    with pytest.raises(NotImplementedError, match="use rollout"):
        loaded.encode(obs[0])


def test_describe_reads_kind_label_and_dt_without_building_a_network(runs):
    from tawm_data.common.units import format_ms
    from tawm_models.loaded.describe import describe

    tawm, fixed, mts3 = (describe(runs / kind) for kind in ("tawm", "fixed", "mts3"))
    assert tawm.kind == "tawm" and tawm.train_dt is None and tawm.label.startswith("tawm-") and tawm.plans_alone
    assert tawm.dt_range[0] < tawm.dt_range[1]
    assert fixed.label == f"fixed-{format_ms(fixed.train_dt)}" and fixed.dt_range == (fixed.train_dt,) * 2
    assert mts3.kind == "mts3" and not mts3.plans_alone and mts3.label == f"mts3-H{mts3.window}"
    assert (mts3.obs_dim, mts3.action_dim) == (39, 4) and mts3.file.suffix == ".pt"
