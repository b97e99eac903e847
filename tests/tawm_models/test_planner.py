"""MPPI: a point mass with a quadratic reward through its true dynamics has a known optimum."""

from __future__ import annotations

import pytest
import torch

from tawm_data.common.errors import UserError
from tawm_models.planner import MPPI, MPPIConfig, act_with_policy, warm_start_mean


class PointMass:
    """z = position (…, 2); a ∈ [-1, 1]² moves it by speed·Δt·a; the reward of a step is
    −|z' − goal|² at its end; no terminal value; the policy prior is a useless zero action."""

    action_dim, discount, time_aware = 2, 1.0, True

    def __init__(self, goal: torch.Tensor, speed: float = 40.0) -> None:
        self.goal, self.speed = goal.unsqueeze(1), speed  # (E, 1, 2) broadcasts over samples

    def encode(self, obs):
        return obs

    def dynamics(self, z, a, dt):
        return z + self.speed * dt * a

    def reward(self, z, a, dt, next_z=None):
        return -(self.dynamics(z, a, dt) - self.goal).square().sum(-1, keepdim=True)

    def value(self, z, a, dt):
        return torch.zeros(*z.shape[:-1], 1)

    def policy(self, z, dt, generator):
        zero = torch.zeros(*z.shape[:-1], 2)
        return zero, zero


def _plan(goals, control_dt=0.025, plan_dt=None, seed=0, **cfg):
    goal = torch.tensor(goals, dtype=torch.float32)
    planner = MPPI(PointMass(goal), MPPIConfig(**cfg), n_envs=len(goals), seed=seed, plan_dt=plan_dt)
    return planner, planner.plan(torch.zeros(len(goals), 2), control_dt)


def test_finds_the_optimum_of_each_environment_in_one_batch():
    # One step of 25 ms moves at most 1.0: goals inside reach are hit exactly in one step
    # (a* = goal), a farther one needs full speed (a* = 1 on that axis, clipped).
    goals = [[0.6, 0.0], [-0.3, 0.45], [2.5, -0.2]]
    _, action = _plan(goals)
    expected = torch.tensor([[0.6, 0.0], [-0.3, 0.45], [1.0, -0.2]])
    assert action.shape == (3, 2)
    assert torch.allclose(action, expected, atol=0.08), action


def test_plan_dt_other_than_the_control_period_sets_the_lookahead():
    # A 1 ms controller: planning in 1 ms steps cannot reach 0.6 within 3 steps (full speed);
    # planning in 25 ms steps sees the goal one step away (a* = 0.6).
    _, short = _plan([[0.6, 0.0]], control_dt=0.001)
    _, long = _plan([[0.6, 0.0]], control_dt=0.001, plan_dt=0.025)
    assert short[0, 0] > 0.9
    assert abs(long[0, 0] - 0.6) < 0.08


def test_same_seed_same_plan_and_reset_forgets_the_warm_start():
    a = _plan([[0.6, 0.0]], seed=3)[1]
    b = _plan([[0.6, 0.0]], seed=3)[1]
    assert torch.equal(a, b)
    planner, _ = _plan([[0.6, 0.0], [0.2, 0.2]])
    assert planner._has_prev.all()
    planner.reset([1])
    assert planner._has_prev.tolist() == [True, False]


def test_warm_start_shifts_by_the_elapsed_fraction_of_a_plan_step():
    prev = torch.arange(1.0, 4.0).view(1, 3, 1)  # plan steps 1, 2, 3
    assert warm_start_mean(prev, 1.0).flatten().tolist() == [2.0, 3.0, 0.0]  # TD-MPC2's shift
    assert warm_start_mean(prev, 0.0).flatten().tolist() == [1.0, 2.0, 3.0]
    assert warm_start_mean(prev, 0.5).flatten().tolist() == [1.5, 2.5, 1.5]
    assert warm_start_mean(prev, 2.0).flatten().tolist() == [3.0, 0.0, 0.0]


def test_refit_is_td_mpc2s_weighted_elite_statistics():
    planner = MPPI(PointMass(torch.zeros(1, 2)), MPPIConfig(num_samples=8, num_elites=2, num_pi_trajs=0, horizon=1), 1)
    value = torch.tensor([[0.0, 2.0]])
    score = torch.softmax(0.5 * value, dim=1)
    elite = torch.tensor([[[[1.0, 0.0], [3.0, 0.0]]]])  # (H=1, E=1, K=2, A=2)
    mean, std = planner._refit(score, elite)
    w = torch.exp(0.5 * (value - value.max()))
    w = w / w.sum()
    ref_mean = (w[0, 0] * 1.0 + w[0, 1] * 3.0)
    ref_std = torch.sqrt(w[0, 0] * (1 - ref_mean) ** 2 + w[0, 1] * (3 - ref_mean) ** 2)
    assert torch.allclose(mean[0, 0, 0], ref_mean) and torch.allclose(std[0, 0, 0], ref_std)
    assert std[0, 0, 1] == 0.05  # clamped to min_std


def test_bad_settings_are_user_errors():
    with pytest.raises(UserError, match="num_elites"):
        MPPIConfig(num_samples=16, num_elites=32).check()
    with pytest.raises(UserError, match="min_std"):
        MPPIConfig(min_std=0.0).check()
    fixed = PointMass(torch.zeros(1, 2))
    fixed.time_aware = False
    with pytest.raises(UserError, match="time-aware"):
        MPPI(fixed, MPPIConfig(), 1, plan_dt=0.025)


def test_policy_alone_acts_with_the_prior_mean():
    model = PointMass(torch.zeros(2, 2))
    assert torch.equal(act_with_policy(model, torch.ones(2, 2), 0.01), torch.zeros(2, 2))


def test_prior_coef_trades_return_for_closeness_to_the_prior():
    # One step, goal 0.6 on x, prior mean 0: maximise -(a - 0.6)² - c·(a_x² + a_y²)/2, whose
    # optimum is a_x = 0.6 / (1 + c/2): 0.6 without the term, 0.3 at c = 2, near 0 at c = 100.
    for c, want in ((0.0, 0.6), (2.0, 0.3), (100.0, 0.6 / 51)):
        _, action = _plan([[0.6, 0.0]], horizon=1, prior_coef=c)
        assert abs(action[0, 0] - want) < 0.06 and abs(action[0, 1]) < 0.06, (c, action)
    with pytest.raises(UserError, match="prior_coef"):
        MPPIConfig(prior_coef=-1.0).check()


def test_prior_mean_traj_makes_the_prior_mean_a_candidate():
    # A prior whose samples are noisy but whose mean is 0: with a dominant prior_coef the plan is
    # exactly the mean trajectory when it is a candidate, and never exactly 0 when it is not.
    class NoisyPrior(PointMass):
        def policy(self, z, dt, generator):
            return torch.rand(*z.shape[:-1], 2, generator=generator) * 2 - 1, torch.zeros(*z.shape[:-1], 2)

    for with_mean in (True, False):
        planner = MPPI(NoisyPrior(torch.tensor([[0.6, 0.0]])), MPPIConfig(
            horizon=1, prior_coef=1e4, prior_mean_traj=with_mean, num_pi_trajs=4, num_samples=16, num_elites=1,
            iterations=1), n_envs=1, seed=0)
        action = planner.plan(torch.zeros(1, 2), 0.025)
        assert torch.equal(action, torch.zeros(1, 2)) == with_mean, action
    with pytest.raises(UserError, match="num-pi-trajs"):
        MPPIConfig(prior_mean_traj=True, num_pi_trajs=0).check()


class DisagreeingHeads(PointMass):
    """No reward; two Q heads at the terminal latent, 2·x and 0: mean x, std |x|."""

    def reward(self, z, a, dt, next_z=None):
        return torch.zeros(*z.shape[:-1], 1)

    def value_heads(self, z, a, dt):
        x = z[..., :1]
        return torch.stack([2 * x, torch.zeros_like(x)])

    def value(self, z, a, dt):
        return self.value_heads(z, a, dt).mean(0)


def test_value_penalty_avoids_where_the_q_heads_disagree():
    # One 25 ms step reaches x = a_x. Mean value x alone: a_x = 1. With penalty 2 the terminal
    # value is x - 2|x|, highest at x = 0.
    for penalty, want in ((0.0, 1.0), (2.0, 0.0)):
        planner = MPPI(DisagreeingHeads(torch.zeros(1, 2)), MPPIConfig(horizon=1, value_penalty=penalty), 1)
        action = planner.plan(torch.zeros(1, 2), 0.025)
        assert abs(action[0, 0] - want) < 0.08, (penalty, action)
    with pytest.raises(UserError, match="value_penalty"):
        MPPIConfig(value_penalty=-1.0).check()
    with pytest.raises(UserError, match="value-penalty"):
        MPPI(PointMass(torch.zeros(1, 2)), MPPIConfig(value_penalty=1.0), 1)


def test_value_heads_of_a_world_model_average_to_its_value():
    from dataclasses import replace

    from tawm_models.planner_models import WorldModelPlanning
    from tawm_models.world_model import WorldModel
    from tests.tawm_models.wm_helpers import TINY

    torch.manual_seed(0)
    z_obs, a = torch.randn(5, 39), torch.rand(5, 4) * 2 - 1
    for num_q in (2, 3):
        pm = WorldModelPlanning(WorldModel(replace(TINY, num_q=num_q), 39, 4, time_aware=True).eval())
        z = pm.encode(z_obs)
        heads = pm.value_heads(z, a, 0.01)
        assert heads.shape == (num_q, 5, 1)
        assert heads.std(0).abs().sum() > 0  # independently initialised heads: the penalty has something to see
        if num_q == 2:  # the planner's value is the mean of two heads
            assert torch.allclose(heads.mean(0), pm.value(z, a, 0.01), atol=1e-6)
