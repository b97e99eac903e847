"""TD-MPC2's update: finite losses, determinism, the Δt contract of batches, the Q-scale."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from tawm_data.common.errors import UserError
from tawm_models.agent import RunningScale, TDMPC2Learner
from tawm_models.config import LearnerConfig
from tests.tawm_models.wm_helpers import TINY, one_thread  # noqa: F401

pytestmark = pytest.mark.usefixtures("one_thread")


def _batch(seed=0, B=16, H=3, dt=None):
    g = torch.Generator().manual_seed(seed)
    return SimpleNamespace(obs=torch.randn(H + 1, B, 39, generator=g), action=torch.rand(H, B, 4, generator=g) * 2 - 1,
                           reward=torch.rand(H, B, generator=g) * 5,
                           dt=torch.full((B,), 0.0125) if dt is None else dt)


def _learner(time_aware=True, seed=0, **kw):
    torch.manual_seed(seed)
    return TDMPC2Learner(TINY, LearnerConfig(**kw), 39, 4, time_aware, None if time_aware else 0.0125)


def _mixed(B=16):
    return torch.exp(torch.linspace(-6.9, -3.0, B))


@pytest.mark.parametrize("integrator", ["euler", "rk4", "rk4-paper"])
def test_update_returns_finite_components_and_changes_weights(integrator):
    from dataclasses import replace
    torch.manual_seed(0)
    learner = TDMPC2Learner(replace(TINY, integrator=integrator), LearnerConfig(), 39, 4, True)
    before = [p.clone() for p in learner.model.parameters()]
    learner.update(_batch(dt=_mixed()))
    out = learner.update(_batch(1, dt=_mixed()))  # zero-init heads pass gradients from update 2 on
    for key in ("consistency", "reward", "value", "frame", "total", "pi", "grad_norm", "pi_scale", "entropy"):
        assert torch.isfinite(torch.tensor(out[key])), key
    cfg = LearnerConfig()
    assert out["total"] == pytest.approx(cfg.consistency_coef * out["consistency"] + 0.1 * out["reward"] + 0.1 * out["value"]
                                         + cfg.frame_coef * out["frame"], rel=1e-5)
    changed = [not torch.equal(b, p) for b, p in zip(before, learner.model.parameters(), strict=True)]
    assert all(changed)  # every component trains (target Q by Polyak)


def test_same_seed_same_bytes_other_seed_other_losses():
    runs = []
    for seed in (0, 0, 1):
        learner = _learner(seed=seed)
        losses = [learner.update(_batch(i, dt=_mixed())) for i in range(3)]
        runs.append((losses, torch.cat([p.flatten() for p in learner.model.state_dict().values()])))
    assert runs[0][0] == runs[1][0] and torch.equal(runs[0][1], runs[1][1])
    assert runs[0][0] != runs[2][0]


def test_evaluate_trains_nothing_and_is_a_function_of_weights():
    learner = _learner()
    learner.update(_batch(dt=_mixed()))
    state = {k: v.clone() for k, v in learner.model.state_dict().items()}
    a, b = learner.evaluate(_batch(5, dt=_mixed())), learner.evaluate(_batch(5, dt=_mixed()))
    assert a == b
    assert all(torch.equal(v, learner.model.state_dict()[k]) for k, v in state.items())
    assert {"consistency_t1", "consistency_t3", "consistency_vs_spread", "reward_r2", "bc"} <= a.keys() and a["bc"] > 0


def test_fixed_learner_refuses_a_batch_at_another_dt():
    learner = _learner(time_aware=False)
    learner.update(_batch())
    with pytest.raises(UserError, match="trained at Δt = 12.5ms"):
        learner.update(_batch(dt=_mixed()))


def test_horizon_mismatch_is_refused():
    with pytest.raises(UserError, match="horizon"):
        _learner(horizon=5).update(_batch(dt=_mixed()))


def test_state_dict_round_trip_continues_identically():
    a = _learner()
    a.update(_batch(0, dt=_mixed()))
    b = _learner(seed=3)
    b.load_state_dict(a.state_dict())
    rng = torch.get_rng_state()
    out_a = a.update(_batch(1, dt=_mixed()))
    torch.set_rng_state(rng)
    assert b.update(_batch(1, dt=_mixed())) == out_a


def test_running_scale_tracks_the_5_95_percentile_range():
    scale = RunningScale(polyak=1.0, device=torch.device("cpu"))
    x = torch.linspace(0, 100, 1001)
    scale.update(x)
    assert scale.value.item() == pytest.approx(90.0, rel=1e-4)
    scale.update(torch.zeros(10))  # a range below 1 is clamped to 1
    assert scale.value.item() == 1.0
    slow = RunningScale(polyak=0.01, device=torch.device("cpu"))
    slow.update(x)
    assert slow.value.item() == pytest.approx(1 + 0.01 * 89, rel=1e-4)


def test_pi_ema_checkpoints_the_average_prior_and_resumes_from_the_online_one():
    a = _learner(pi_ema=0.5)
    average = {k: v.clone() for k, v in a.model._pi.state_dict().items()}
    for i in range(3):
        a.update(_batch(i, dt=_mixed()))
        for k, v in a.model._pi.state_dict().items():  # the average after each update, by hand
            average[k] = torch.lerp(average[k], v, 0.5)
    state = a.state_dict()
    for k, v in a.model._pi.state_dict().items():
        assert torch.equal(state["pi_online"][k], v)
        assert torch.allclose(state["model"][f"_pi.{k}"], average[k], rtol=0, atol=1e-7)
    assert any(not torch.equal(state["model"][f"_pi.{k}"], v) for k, v in a.model._pi.state_dict().items())
    b = _learner(seed=3, pi_ema=0.5)
    b.load_state_dict(state)
    rng = torch.get_rng_state()
    out_a = a.update(_batch(3, dt=_mixed()))
    torch.set_rng_state(rng)
    assert b.update(_batch(3, dt=_mixed())) == out_a
    assert all(torch.equal(v, b.state_dict()["model"][k]) for k, v in a.state_dict()["model"].items())
    plain = _learner(seed=3)  # without the option a checkpoint's prior is the online one
    assert "pi_online" not in plain.state_dict()
    with pytest.raises(UserError, match="without --learner.pi-ema"):
        _learner(pi_ema=0.5).load_state_dict(plain.state_dict())
    with pytest.raises(UserError, match="pi-ema"):
        _learner(pi_ema=1.0)


def test_consistency_dt_power_weights_each_sample_by_inverse_dt_with_mean_one():
    learner = _learner(consistency_dt_power=2.0)
    H, B, Z = 3, 4, 5
    g = torch.Generator().manual_seed(0)
    pred, target = torch.randn(H, B, Z, generator=g), torch.randn(H, B, Z, generator=g)
    dt = torch.tensor([0.001, 0.002, 0.025, 0.05])
    per_sample = (pred - target).square().mean(dim=2)
    w = dt.double() ** -2
    expected = (per_sample * (w / w.mean()).float()).mean(dim=1)
    torch.testing.assert_close(learner._consistency(pred, target, dt), expected)
    # Equal Δt, power 0 and the fixed model (dt None) all give the plain mean.
    plain = per_sample.mean(dim=1)
    torch.testing.assert_close(learner._consistency(pred, target, torch.full((B,), 0.01)), plain)
    torch.testing.assert_close(_learner(consistency_dt_power=0.0)._consistency(pred, target, dt), plain)
    torch.testing.assert_close(learner._consistency(pred, target, None), plain)
    # The 1 ms sample carries 2500x the weight of the 50 ms one.
    assert not torch.allclose(learner._consistency(pred, target, dt), plain)


def test_consistency_vs_step_is_one_for_dynamics_that_stand_still():
    """Relative to each step's own change of the encoded latent: a model whose latent never moves
    scores exactly 1 on one-step sequences, whatever the batch's spread."""
    learner = _learner(horizon=1)
    learner.model.dynamics = lambda z, a, dt: z
    scores = learner.evaluate(_batch(3, H=1, dt=_mixed()))
    assert scores["consistency_vs_step"] == pytest.approx(1.0, rel=1e-5)
    assert scores["consistency_vs_spread"] != pytest.approx(1.0, rel=1e-3)
