"""Time-consistent returns (per-second discount, integrated reward) and the paper's Δt unit."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from tawm_data.common.errors import UserError
from tawm_models.agent import TDMPC2Learner
from tawm_models.config import LearnerConfig
from tawm_models.planner_models import WorldModelPlanning
from tawm_models.time import INTEGRATORS
from tawm_models.world_model import WorldModel
from tests.tawm_models.test_agent import _batch
from tests.tawm_models.wm_helpers import TINY, one_thread  # noqa: F401

pytestmark = pytest.mark.usefixtures("one_thread")
DTS = torch.tensor([0.0125, 0.025, 0.05, 0.001])


def _learner(time_aware=True, **kw):
    torch.manual_seed(0)
    learner = TDMPC2Learner(TINY, LearnerConfig(**kw), 39, 4, time_aware, None if time_aware else 0.025)
    with torch.no_grad():  # non-zero Q (the init zeroes the Q heads' output layer)
        for p in learner.model.parameters():
            p.add_(0.3 * torch.randn(p.shape, generator=torch.Generator().manual_seed(p.numel())))
        learner.model.soft_update_target_Q(1.0)
    return learner


def _losses(learner, batch):
    return learner.evaluate(batch, seed=3)


@pytest.mark.parametrize("time_aware", [True, False])
def test_per_second_discount_is_gamma_to_the_dt_over_dt_ref(time_aware):
    learner = _learner(time_aware, discount_per="second", discount=0.9, dt_ref=0.025)
    dt = DTS if time_aware else torch.full((4,), 0.025)
    learner._unpack(_batch(B=4, dt=dt))
    want = 0.9 ** (dt.double() / 0.025)
    torch.testing.assert_close(learner._gamma.squeeze(-1).double(), want, rtol=1e-6, atol=0)
    step = _learner(time_aware, discount=0.9, discount_per="step")
    step._unpack(_batch(B=4, dt=dt))
    assert step._gamma == 0.9


def test_the_td_target_uses_the_discount_per_second_and_equals_per_step_at_dt_ref():
    at_ref = _batch(B=8, dt=torch.full((8,), 0.025))
    mixed = _batch(B=4, dt=DTS)
    step, second = _learner(discount_per="step"), _learner(discount_per="second")
    assert _losses(step, at_ref)["value"] == _losses(second, at_ref)["value"]
    assert _losses(step, mixed)["value"] != _losses(second, mixed)["value"]


def test_integrated_reward_is_the_integral_over_dt_ref_and_needs_the_batch_field():
    batch = _batch(B=4, dt=DTS)
    batch.reward_integral = torch.rand(3, 4, generator=torch.Generator().manual_seed(1)) * 0.01
    learner = _learner(reward="integrated", dt_ref=0.02)
    torch.testing.assert_close(learner._reward(batch), batch.reward_integral / 0.02)
    # equal to the end reward where the integral is that reward over Δt_ref: same losses
    same = _batch(B=4, dt=DTS)
    same.reward_integral = same.reward * 0.02
    assert _losses(learner, same) == pytest.approx(_losses(_learner(dt_ref=0.02), same), rel=1e-5)
    with pytest.raises(UserError, match="--learner.reward integrated needs batches with reward_integral"):
        learner._reward(_batch(B=4, dt=DTS))


def test_planning_discounts_per_second_as_the_value_was_trained():
    model = WorldModel(TINY, 39, 4, time_aware=True)
    per_second = WorldModelPlanning(model, discount=0.9, discount_per="second", dt_ref=0.025)
    assert per_second.discount_at(0.05) == pytest.approx(0.81) and per_second.discount_at(0.025) == pytest.approx(0.9)
    assert WorldModelPlanning(model, discount=0.9).discount_at(0.05) == 0.9


@torch.no_grad()
def test_paper_unit_reads_a_tenth_of_the_control_period():
    torch.manual_seed(0)
    period = WorldModel(replace(TINY, dt_input="raw"), 39, 4, time_aware=True)
    paper = WorldModel(replace(TINY, dt_input="raw", dt_unit="paper"), 39, 4, time_aware=True)
    paper.load_state_dict(period.state_dict())
    z, a = period.encode(torch.randn(5, 39)), torch.rand(5, 4) * 2 - 1
    dt = torch.tensor([0.01, 0.05, 0.1, 0.25, 0.5])
    for integrator in ("euler", "rk4-paper"):
        period._integrate = paper._integrate = INTEGRATORS[integrator]
        torch.testing.assert_close(paper.dynamics(z, a, dt), period.dynamics(z, a, dt / 10))
    torch.testing.assert_close(paper.reward(z, a, dt), period.reward(z, a, dt / 10))
    assert not torch.allclose(paper.dynamics(z, a, dt), period.dynamics(z, a, dt))
