"""The world model: laws, shapes and dtypes of every option, the fixed-Δt contract, presets."""

from __future__ import annotations

import itertools

import pytest
import torch

from tawm_data.common.errors import UserError
from tawm_models.config import ModelConfig
from tawm_models.world_model import WorldModel
from tests.tawm_models.wm_helpers import TINY, one_thread  # noqa: F401

pytestmark = pytest.mark.usefixtures("one_thread")


OPTIONS = list(itertools.product(("euler", "rk4", "rk4-paper"), ("log10", "ln", "linear"), ("log", "raw"),
                                 ("renorm", "authors", "exp")))


def _model(time_aware=True, **kw) -> WorldModel:
    torch.manual_seed(0)
    cfg = ModelConfig(**{**TINY.__dict__, **kw})
    model = WorldModel(cfg, obs_dim=39, action_dim=4, time_aware=time_aware, train_dt=None if time_aware else 0.0125)
    for p in model.parameters():  # non-trivial weights (the init zeroes reward and Q outputs)
        p.data.normal_(0, 0.3)
    return model


def _simplex(model, *lead):
    return model.encode(torch.randn(*lead, 39))


@pytest.mark.parametrize("integrator,latent_norm,tau", list(itertools.product(
    ("euler", "rk4", "rk4-paper"), ("renorm", "authors", "exp"), ("log10", "linear"))))
def test_zero_dt_leaves_latent_unchanged_exactly(integrator, latent_norm, tau):
    model = _model(integrator=integrator, tau=tau, latent_norm=latent_norm)
    with torch.no_grad():
        # on and off the simplex (the exp step is defined on the simplex only)
        for z in (_simplex(model, 64), *([] if latent_norm == "exp" else [torch.randn(64, 16) * 5])):
            a = torch.rand(64, 4) * 2 - 1
            assert torch.equal(model.dynamics(z, a, torch.zeros(64)), z)


@pytest.mark.parametrize("integrator,tau,dt_input,latent_norm", OPTIONS)
def test_shapes_and_dtypes_of_every_option(integrator, tau, dt_input, latent_norm):
    model = _model(integrator=integrator, tau=tau, dt_input=dt_input, latent_norm=latent_norm)
    for lead in ((8,), (3, 8)):
        z = _simplex(model, *lead)
        a = torch.rand(*lead, 4) * 2 - 1
        dt = torch.full((8,), 0.02)
        assert z.shape == (*lead, 16) and z.dtype == torch.float32
        assert model.dynamics(z, a, dt).shape == z.shape
        assert model.dynamics(z, a, dt).dtype == torch.float32
        assert model.reward(z, a, dt).shape == (*lead, 101)
        assert model.predict_reward(z, a, dt).shape == (*lead, 1)
        assert model.Q(z, a, dt, "all").shape == (2, *lead, 101)
        for kind in ("min", "avg"):
            assert model.Q(z, a, dt, kind).shape == (*lead, 1)
            assert model.Q(z, a, dt, kind, target=True).shape == (*lead, 1)
        action, info = model.pi(z, dt)
        assert action.shape == (*lead, 4) and info["log_prob"].shape == (*lead, 1)
        assert action.abs().max() <= 1 and info["mu"].abs().max() <= 1
    assert model.dynamics(z, a, 0.01).shape == z.shape  # a float Δt broadcasts


def test_latent_norm_variants():
    dt = torch.full((32,), 0.02)
    tau = 5 + torch.log10(dt[0])
    for norm, group_sum in (("renorm", 1.0), ("authors", 1.0 + tau.item())):
        model = _model(latent_norm=norm, tau="log10")
        z = _simplex(model, 32)
        z2 = model.dynamics(z, torch.zeros(32, 4), dt)
        sums = z2.unflatten(-1, (2, 8)).sum(-1)
        assert torch.allclose(sums, torch.full_like(sums, group_sum), atol=1e-5), norm


def test_exp_step_stays_on_the_simplex_and_moves_in_proportion_to_linear_tau():
    model = _model(latent_norm="exp", tau="linear")
    z = _simplex(model, 32)
    a = torch.rand(32, 4) * 2 - 1
    with torch.no_grad():
        for dt_ms in (1.0, 10.0, 50.0):
            z2 = model.dynamics(z, a, torch.full((32,), dt_ms / 1000))
            sums = z2.unflatten(-1, (2, 8)).sum(-1)
            assert torch.allclose(sums, torch.ones_like(sums), atol=1e-5) and (z2 > 0).all()
        # log z' - log z = τ·d up to each group's constant: at 1 ms a fiftieth of the 50 ms move
        d = model._dynamics(torch.cat([z, a, model._dt_input(torch.full((32, 1), 0.05))], -1))
        z50 = model.dynamics(z, a, torch.full((32,), 0.05))
        rate = (z50.log() - z.log()).unflatten(-1, (2, 8))
        rate = rate - rate.mean(-1, keepdim=True)
        want = d.unflatten(-1, (2, 8)) - d.unflatten(-1, (2, 8)).mean(-1, keepdim=True)
        assert torch.allclose(rate, want, atol=1e-4)
        # a small τ moves z little whatever d says: |z' - z| shrinks with Δt
        gaps = [(model.dynamics(z, a, torch.full((32,), t)) - z).abs().max() for t in (0.05, 0.005, 0.0005)]
        assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 0.05 * gaps[0]


def test_exp_step_starts_as_a_latent_hold():
    # At TD-MPC2's init d's output is small: the exp step barely moves z at 1 ms, while the
    # renorm step moves it 2/3 of the way to SimNorm(d), a near-uniform point.
    moves = {}
    for norm, tau in (("exp", "linear"), ("renorm", "log10")):
        torch.manual_seed(0)
        cfg = ModelConfig(**{**TINY.__dict__, "latent_norm": norm, "tau": tau})
        model = WorldModel(cfg, obs_dim=39, action_dim=4, time_aware=True)
        z = model.encode(torch.randn(64, 39))
        with torch.no_grad():
            moves[norm] = (model.dynamics(z, torch.rand(64, 4) * 2 - 1, torch.full((64,), 0.001)) - z).abs().mean()
    assert moves["exp"] < 0.01 * moves["renorm"], moves


def test_ln_tau_freezes_dynamics_below_6_7ms():
    model = _model(tau="ln")
    z = _simplex(model, 4)
    assert torch.equal(model.dynamics(z, torch.ones(4, 4), torch.full((4,), 0.005)), z)
    assert not torch.equal(model.dynamics(z, torch.ones(4, 4), torch.full((4,), 0.01)), z)


def test_time_aware_model_needs_dt_and_uses_it():
    model = _model()
    z, a = _simplex(model, 4), torch.zeros(4, 4)
    with pytest.raises(UserError, match="needs Δt"):
        model.reward(z, a)
    assert not torch.allclose(model.reward(z, a, 0.001), model.reward(z, a, 0.05))
    assert not torch.allclose(model.pi(z, 0.001)[1]["mu"], model.pi(z, 0.05)[1]["mu"])


def test_fixed_model_refuses_other_dt():
    model = _model(time_aware=False)
    z, a = _simplex(model, 4), torch.zeros(4, 4)
    same = model.dynamics(z, a)
    assert torch.equal(model.dynamics(z, a, torch.full((4,), 0.0125)), same)
    for call in (lambda: model.dynamics(z, a, 0.025), lambda: model.reward(z, a, torch.full((4,), 0.001)),
                 lambda: model.Q(z, a, 0.0025)):
        with pytest.raises(UserError, match="trained at Δt = 12.5ms"):
            call()


def test_encoder_ignores_dt_and_fixed_model_has_no_dt_inputs():
    ta, fx = _model(), _model(time_aware=False)
    assert ta._encoder[0].in_features == fx._encoder[0].in_features == 39
    assert ta._dynamics[0].in_features == fx._dynamics[0].in_features + 1
    assert ta._pi[0].in_features == fx._pi[0].in_features + 1


def test_init_predicts_zero_reward_and_value():
    model = WorldModel(TINY, 39, 4, True)
    z, a = model.encode(torch.randn(5, 39)), torch.zeros(5, 4)
    assert torch.allclose(model.predict_reward(z, a, 0.01), torch.zeros(5, 1), atol=1e-6)
    assert torch.allclose(model.Q(z, a, 0.01, "avg"), torch.zeros(5, 1), atol=1e-6)


def test_polyak_target_update():
    model = _model()
    before = [p.clone() for p in model._target_Qs.parameters()]
    online = list(model._Qs.parameters())
    model.soft_update_target_Q(0.25)
    for b, t, o in zip(before, model._target_Qs.parameters(), online, strict=True):
        assert torch.allclose(t, b + 0.25 * (o - b))
    assert all(not p.requires_grad for p in model._target_Qs.parameters())


@pytest.mark.parametrize("preset,params", [(1, 1_213_879), (5, 4_955_238)])
def test_presets_have_td_mpc2_sizes(preset, params):
    # Fixed-Δt counts equal TD-MPC2's for 39-D observations and 4-D actions (preset 1: 1.21 M),
    # with its R(z, a); a next-latent reward head lacks the action's 4 × mlp_dim input weights.
    tdmpc2 = WorldModel(ModelConfig(preset=preset, reward_input="latent-action"), 39, 4, False, 0.0125)
    assert tdmpc2.total_params == params
    mlp_dim = ModelConfig(preset=preset).resolved().mlp_dim
    assert WorldModel(ModelConfig(preset=preset), 39, 4, False, 0.0125).total_params == params - 4 * mlp_dim


def test_preset_19_widths():
    cfg = ModelConfig(preset=19).resolved()
    assert (cfg.enc_dim, cfg.mlp_dim, cfg.latent_dim, cfg.num_enc_layers, cfg.num_q) == (1024, 1024, 768, 3, 5)


def test_bad_sizes_are_refused():
    with pytest.raises(UserError, match="multiple of simnorm_dim"):
        WorldModel(ModelConfig(latent_dim=20), 39, 4, True)
    with pytest.raises(UserError, match="train_dt"):
        WorldModel(TINY, 39, 4, False)
