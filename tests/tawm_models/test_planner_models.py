"""TD-MPC2 world models as planning models: Δt handling of each mode, MPPI on a real network."""

from __future__ import annotations

import pytest
import torch

from tawm_data.common.errors import UserError
from tawm_models.config import ModelConfig
from tawm_models.planner import MPPI, MPPIConfig
from tawm_models.planner_models import WorldModelPlanning, adjusted_steps, divides
from tawm_models.world_model import WorldModel

TINY = ModelConfig(enc_dim=32, mlp_dim=32, latent_dim=16, num_enc_layers=2, num_q=2)
SMALL_MPPI = MPPIConfig(iterations=2, num_samples=32, num_elites=4, num_pi_trajs=4)


def _model(time_aware: bool) -> WorldModel:
    torch.manual_seed(0)
    model = WorldModel(TINY, 39, 4, time_aware=time_aware, train_dt=None if time_aware else 0.0125).eval()
    for p in model.parameters():  # non-trivial weights (the init zeroes reward and Q outputs)
        p.data.normal_(0, 0.3)
    return model


def _count_dynamics(model: WorldModel) -> list:
    calls = []
    original = model.dynamics

    def counted(z, a, dt=None):
        calls.append(dt)
        return original(z, a, dt)

    model.dynamics = counted
    return calls


@pytest.mark.parametrize("dt,n", [(0.0125, 1), (0.05, 4), (0.03, 2), (0.005, 1), (0.025, 2)])
def test_adjusted_mode_applies_the_fixed_model_round_dt_over_train_dt_times(dt, n):
    model = _model(time_aware=False)
    calls = _count_dynamics(model)
    adapter = WorldModelPlanning(model, "adjusted")
    z, a = model.encode(torch.randn(5, 39)), torch.rand(5, 4) * 2 - 1
    with torch.no_grad():
        out = adapter.dynamics(z, a, dt)
        ref = z
        for _ in range(n):
            ref = model._dynamics(torch.cat([ref, a], -1))
    assert len(calls) == n == adjusted_steps(dt, 0.0125) and calls == [None] * n
    assert torch.allclose(out, ref)
    assert bool(adapter.note(dt)) == (not divides(dt, 0.0125))


@pytest.mark.parametrize("dt,n_round,n_ceil", [(0.025, 1, 1), (0.05, 2, 2), (0.03, 1, 2), (0.035, 1, 2),
                                                (0.04, 2, 2), (0.01, 1, 1), (0.1, 4, 4), (0.26, 10, 11)])
def test_adjusted_rules_round_and_the_authors_ceil(dt, n_round, n_ceil):
    assert adjusted_steps(dt, 0.025) == adjusted_steps(dt, 0.025, "round") == n_round
    assert adjusted_steps(dt, 0.025, "ceil") == n_ceil
    model = _model(time_aware=False)
    calls = _count_dynamics(model)
    z, a = model.encode(torch.randn(3, 39)), torch.rand(3, 4) * 2 - 1
    with torch.no_grad():
        WorldModelPlanning(model, "adjusted", adjust="ceil").dynamics(z, a, dt * 0.5)  # train Δt 12.5 ms
    assert len(calls) == n_ceil


def test_an_unknown_adjust_rule_is_refused_in_one_line():
    with pytest.raises(UserError, match="unknown adjusted-mode rule 'floor': use one of round, ceil"):
        WorldModelPlanning(_model(time_aware=False), "adjusted", adjust="floor")
    with pytest.raises(UserError, match="unknown adjusted-mode rule"):
        adjusted_steps(0.05, 0.025, "floor")


def test_direct_mode_applies_once_and_time_aware_passes_dt():
    fixed = _model(time_aware=False)
    calls = _count_dynamics(fixed)
    z, a = fixed.encode(torch.randn(5, 39)), torch.rand(5, 4) * 2 - 1
    with torch.no_grad():
        WorldModelPlanning(fixed, "direct").dynamics(z, a, 0.05)
    assert calls == [None]
    aware = _model(time_aware=True)
    adapter = WorldModelPlanning(aware)
    with torch.no_grad():
        for dt in (0.001, 0.02):
            assert torch.equal(adapter.dynamics(z, a, dt), aware.dynamics(z, a, dt))
            assert torch.equal(adapter.reward(z, a, dt), aware.predict_reward(z, a, dt))
        assert not torch.equal(adapter.dynamics(z, a, 0.001), adapter.dynamics(z, a, 0.02))


def test_modes_must_fit_the_model():
    with pytest.raises(UserError, match="time-aware"):
        WorldModelPlanning(_model(True), "adjusted")
    with pytest.raises(UserError, match="direct or adjusted"):
        WorldModelPlanning(_model(False), "time-aware")


@pytest.mark.parametrize("time_aware,mode", [(True, "time-aware"), (False, "direct"), (False, "adjusted")])
def test_mppi_plans_a_batch_of_environments_with_a_world_model(time_aware, mode):
    adapter = WorldModelPlanning(_model(time_aware), mode)
    obs = torch.randn(3, 39)
    actions = [MPPI(adapter, SMALL_MPPI, n_envs=3, seed=1).plan(obs, 0.025) for _ in range(2)]
    assert actions[0].shape == (3, 4) and actions[0].abs().max() <= 1
    assert torch.equal(actions[0], actions[1])  # seeded
    assert not torch.equal(actions[0][0], actions[0][1])  # each environment plans for its own state
