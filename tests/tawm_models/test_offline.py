"""The offline options of the TD-MPC2 learner: behaviour cloning on the prior, the in-sample
(dataset-action) TD target with IQL's expectile weights, and their refusals."""

from __future__ import annotations

import pytest
import torch

from tawm_data.common.errors import UserError
from tawm_models.agent import TDMPC2Learner
from tawm_models.config import LearnerConfig
from tests.tawm_models.test_agent import _batch, _learner
from tests.tawm_models.wm_helpers import TINY, one_thread  # noqa: F401

pytestmark = pytest.mark.usefixtures("one_thread")


def _prior_gap(learner: TDMPC2Learner, batch) -> float:
    """Mean squared distance between the prior's mean action and the batch's actions."""
    with torch.no_grad():
        z = learner.model.encode(batch.obs[:-1])
        _, info = learner.model.pi(z, batch.dt)
    return float((info["mu"] - batch.action).square().mean())


@pytest.mark.parametrize("time_aware", [True, False])
def test_behaviour_cloning_pulls_the_prior_to_the_dataset_actions(time_aware):
    batch = _batch(seed=3)
    batch.action = torch.full_like(batch.action, 0.6) * torch.tensor([1.0, -1.0, 0.5, -0.5])  # one action to copy
    gaps = {}
    for bc in (0.0, 2.5):
        learner = _learner(time_aware, seed=1, bc_coef=bc, lr=3e-3)
        _, action, _, dt = learner._unpack(batch)
        with torch.no_grad():
            zs = learner.model.encode(batch.obs)  # fixed latents and a fixed (untrained) Q: only the prior moves
        start = _prior_gap(learner, batch)
        logged = [learner._update_pi(zs, dt, action)["bc"] for _ in range(150)]
        gaps[bc] = _prior_gap(learner, batch)
    assert gaps[2.5] < 0.05 * start and gaps[2.5] < 0.1 * gaps[0.0]
    assert logged[-1] < 0.1 * logged[0]  # the logged term is the distance that fell


def test_dataset_target_uses_the_next_dataset_action_and_the_policy_target_does_not():
    batch = _batch(seed=4, H=3)
    learner = _learner(True, seed=2, value_target="dataset", polyak=1.0, discount_per="step")  # γ = 0.95 below
    for _ in range(3):  # Q's output layer starts at zero: train it (the target copies it, polyak 1)
        learner.update(batch)
    obs, action, reward, dt = learner._unpack(batch)
    m = learner.model
    with torch.no_grad():
        next_z = m.encode(obs[1:])
        td = learner._td_target(next_z, action, reward, dt, None)
        by_hand = reward[:-1] + 0.95 * m.Q(next_z[:-1], action[1:], dt, "min", target=True)
        other = reward[:-1] + 0.95 * m.Q(next_z[:-1], -action[1:], dt, "min", target=True)
    assert td.shape == (2, 16, 1) and torch.equal(td, by_hand) and not torch.equal(td, other)
    policy = _learner(True, seed=2)
    policy._unpack(batch)  # sets the batch's discount
    with torch.no_grad():
        assert policy._td_target(next_z, action, reward, dt, torch.Generator().manual_seed(0)).shape == (3, 16, 1)
    assert all(torch.isfinite(torch.tensor(v)) for v in learner.update(batch).values())


def test_expectile_weights_are_one_at_a_half_and_asymmetric_above():
    learner = _learner(True, expectile=0.9)
    logits = torch.randn(2, 3, 5, TINY.num_bins)
    q = learner.model.two_hot.decode(logits)
    td = q.mean(0) + torch.linspace(-1, 1, 5).view(1, 5, 1)  # some targets above Q, some below
    w = learner._expectile_weight(logits, td)
    assert torch.allclose(w[td.unsqueeze(0).expand_as(q) > q], torch.tensor(1.8))
    assert torch.allclose(w[td.unsqueeze(0).expand_as(q) < q], torch.tensor(0.2))
    assert float(_learner(True)._expectile_weight(logits, td)) == 1.0


@pytest.mark.parametrize("kw, message", [
    (dict(value_target="dataset", horizon=1), "horizon >= 2"),
    (dict(expectile=1.0), "0 < --learner.expectile < 1"),
    (dict(bc_coef=-1.0), "bc-coef >= 0"),
    (dict(consistency_coef=float("nan")), "consistency-coef nan"),
    (dict(consistency_dt_power=float("inf")), "consistency-dt-power inf"),
    (dict(reward_coef=-0.1), "reward-coef -0.1"),
    (dict(value_coef=float("-inf")), "value-coef -inf"),
    (dict(frame_coef=-1.0), "frame-coef -1.0"),
])
def test_bad_offline_options_are_refused_in_one_line(kw, message):
    with pytest.raises(UserError, match=message):
        TDMPC2Learner(TINY, LearnerConfig(**kw), 39, 4, True)


def test_model_loss_is_the_selection_metric_and_excludes_the_value_term():
    learner = _learner(True, seed=5)
    out = learner.evaluate(_batch(seed=5))
    cfg = learner.cfg
    assert out["model_loss"] == pytest.approx(cfg.consistency_coef * out["consistency"] + cfg.reward_coef * out["reward"]
                                              + cfg.frame_coef * out["frame"], rel=1e-5)
    assert out["total"] == pytest.approx(out["model_loss"] + cfg.value_coef * out["value"], rel=1e-5)
    assert TDMPC2Learner.selection_metric == "model_loss"


def test_the_frame_loss_is_off_at_zero_and_trains_a_decoder_of_the_frames_when_on():
    batch = _batch(seed=6)
    off = _learner(True, seed=6, frame_coef=0.0)
    assert LearnerConfig().frame_coef == 1.0 and off.decoder is None and "frame" not in off.evaluate(batch) and "decoder" not in off.state_dict()
    on = _learner(True, seed=6, frame_coef=1.0, lr=3e-3)
    before = on.evaluate(batch)
    assert before["model_loss"] == pytest.approx(on.cfg.consistency_coef * before["consistency"]
                                                 + on.cfg.reward_coef * before["reward"] + before["frame"], rel=1e-5)
    for _ in range(60):
        on.update(batch)
    after = on.evaluate(batch)
    # random frames are more than a 16-D latent holds, but the decoder and the latent move towards them
    assert after["frame"] < 0.95 * before["frame"]
    assert on.frame_batches == 60  # the scale is the training batches' (here: one batch's) variance
    torch.testing.assert_close(on.frame_var, batch.obs[..., :18].reshape(-1, 18).var(0))
    on.model.eval()
    with torch.no_grad():  # by hand: every decoded latent against its frame, in std units, rho**t weights
        obs, action, reward, dt = on._unpack(batch)
        zs = on._losses(obs, action, reward, dt, torch.Generator().manual_seed(0))["_zs"]
        frame = batch.obs[..., :18]
        err = ((on.decoder(zs) - frame) / frame.reshape(-1, 18).std(0)).square().mean(dim=(1, 2))
        by_hand = float((err * 0.5 ** torch.arange(4)).sum() / 4)
        assert on._frame_loss(zs, obs).item() == pytest.approx(by_hand, rel=1e-5)
        assert on.frame_batches == 60  # evaluation reads the scale and leaves it alone
    resumed = _learner(True, seed=7, frame_coef=1.0)
    resumed.load_state_dict(on.state_dict())
    assert torch.equal(resumed.decoder.weight, on.decoder.weight) and torch.equal(resumed.frame_var, on.frame_var)
    with pytest.raises(UserError, match="without --learner.frame-coef"):
        _learner(True, seed=7, frame_coef=1.0).load_state_dict(off.state_dict())


def test_the_frame_loss_leaves_static_dimensions_out_and_is_not_thrown_by_a_still_batch():
    learner = _learner(True, seed=8, frame_coef=1.0)
    batch = _batch(seed=8)
    batch.obs[..., 7] = 0.25  # static everywhere: never a target
    learner.update(batch)
    assert learner.frame_var[7] == 0
    still = _batch(seed=9)
    still.obs[..., 4] = 0.1 + 1e-6 * torch.randn(still.obs.shape[:-1])  # an object at rest in this batch only
    with torch.no_grad():
        loss = learner.evaluate(still)["frame"]
    assert loss < 10.0  # in the training batches' units, not this batch's ~1e-6
