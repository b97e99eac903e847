"""MTS3 learns: held-out NLL on a system with a slow hidden parameter, and on a real store.

Thresholds were measured with one thread (figures below). On the
oscillators below, 300 updates of the default (authors') parametrisation take the held-out
open-loop NLL after a 2·H context from 6.25-6.46 to 1.54-2.80, its RMSE to 0.302-0.333
(seeds 0-4). Broken variants trained the same way: fed no actions 2.95-4.27 / 0.453-0.463,
task SSM cut off from the worker (C = 0) 2.50-6.73 / 0.405-0.433, no masking > 700 / > 1.04.
The NLL bounds catch a model that does not learn or diverges open loop; the RMSE bound is the
one that separates the broken variants.
"""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from tawm_models.mts3 import Mts3Config, Mts3Learner, gaussian_nll, obs_normalisation

STEPS, H = 30, 5
CFG = dict(window=H, latent_obs_dim=8, obs_encoder_hidden=(32,), abstract_encoder_hidden=(64,),
           decoder_hidden=(64,), control_hidden=(32,))


pytestmark = pytest.mark.usefixtures("one_thread")


def oscillators(n: int, steps: int, seed: int, dt: float = 0.05) -> SimpleNamespace:
    """Two damped springs driven by held actions; the stiffness (MTS3's slow "task") differs
    per sequence and must be inferred from the context. Observations: positions, velocities."""
    gen = torch.Generator().manual_seed(seed)
    k = 2.0 + 6.0 * torch.rand(n, 2, generator=gen)
    x, v = 0.5 * torch.randn(n, 2, generator=gen), 0.5 * torch.randn(n, 2, generator=gen)
    draws = 2 * torch.rand(steps, n, 2, generator=gen) - 1
    change = torch.rand(steps, n, 1, generator=gen) < 0.3
    change[0] = True
    action = torch.empty(steps, n, 2)
    obs = [torch.cat([x, v], -1)]
    for t in range(steps):
        action[t] = torch.where(change[t], draws[t], action[t - 1] if t else draws[t])
        v = v + dt * (-k * x - 0.3 * v + 2.0 * action[t])
        x = x + dt * v
        obs.append(torch.cat([x, v], -1))
    noisy = torch.stack(obs) + 0.01 * torch.randn(steps + 1, n, 4, generator=gen)
    return SimpleNamespace(obs=noisy, action=action, dt=torch.full((n,), dt))


def rows(b: SimpleNamespace, idx: torch.Tensor) -> SimpleNamespace:
    return SimpleNamespace(obs=b.obs[:, idx], action=b.action[:, idx], dt=b.dt[idx])


@pytest.fixture(scope="module")
def trained():
    train, test = oscillators(256, STEPS, seed=100), oscillators(128, STEPS, seed=200)
    mean, std = obs_normalisation(train.obs)
    ln = Mts3Learner(Mts3Config(**CFG, seed=0), 4, 2, mean, std, "cpu")
    before = ln.evaluate(test)
    gen = torch.Generator().manual_seed(0)
    losses = [ln.update(rows(train, torch.randint(0, 256, (32,), generator=gen)))["loss"] for _ in range(300)]
    return SimpleNamespace(learner=ln, test=test, before=before, after=ln.evaluate(test), losses=losses)


def test_training_lowers_held_out_open_loop_nll_by_the_measured_margin(trained):
    before, after = trained.before, trained.after
    assert np.isfinite(trained.losses).all()
    assert before["nll_open_loop"] - after["nll_open_loop"] > 3.0  # measured 3.58-4.71
    assert after["nll_open_loop"] < 3.2  # measured 1.54-2.80
    # open loop after a 2·H context, against holding the last context observation
    ln, test = trained.learner, trained.test
    ctx = 2 * H
    held = ln.model.normalise(test.obs)
    hold_rmse = float(torch.sqrt(((held[ctx:] - held[ctx - 1]) ** 2).mean()))  # 1.29
    assert after["rmse_open_loop"] < 0.29 * hold_rmse  # 0.374; measured 0.302-0.333, broken >= 0.405


def test_predict_is_the_open_loop_evaluation_in_observation_units(trained):
    ln, test, ctx = trained.learner, trained.test, 2 * H
    mean, var = ln.predict(test.obs[:ctx], test.action[: ctx - 1], test.action[ctx - 1 :])
    assert mean.shape == (STEPS - ctx + 1, 128, 4)
    target = ln.model.normalise(test.obs[ctx:])
    norm_mean = ln.model.normalise(mean)
    norm_var = var / ln.model.obs_std**2
    nll = float(gaussian_nll(target, norm_mean, norm_var))
    assert nll == pytest.approx(trained.after["nll_open_loop"], rel=1e-4)


def first_unseen(ln: Mts3Learner, test: SimpleNamespace, shown: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Predictive N(o_c) for c = 2H + 5, 2H + 10, ... with o_0..o_{shown(c)-1} shown: (mean, var, target)."""
    obs, action, target = ln._sequences(test)
    cuts = range(2 * H + 5, STEPS, 5)
    means, variances = [], []
    with torch.no_grad():
        for c in cuts:
            valid = torch.zeros(obs.shape[:2], dtype=torch.bool)
            valid[: shown if shown else c] = True
            out = ln.model(obs, action, valid)
            means.append(out.mean[c - 1])  # step c-1 predicts o_c
            variances.append(out.var[c - 1])
    return torch.stack(means), torch.stack(variances), torch.stack([target[c - 1] for c in cuts])


def test_with_all_observations_shown_the_posterior_beats_the_prior(trained):
    """o_c predicted from beliefs conditioned on o_0..o_{c-1} (posteriors all the way) against the
    same o_c predicted from the 2·H context alone (priors since then). Everything from o_c on is
    masked, so no belief has seen o_c or later: the window look-ahead plays no part."""
    ln, test = trained.learner, trained.test
    post_mean, post_var, target = first_unseen(ln, test, shown=0)
    prior_mean, prior_var, _ = first_unseen(ln, test, shown=2 * H)
    post_nll, prior_nll = gaussian_nll(target, post_mean, post_var), gaussian_nll(target, prior_mean, prior_var)
    post_rmse = torch.sqrt(((post_mean - target) ** 2).mean())
    prior_rmse = torch.sqrt(((prior_mean - target) ** 2).mean())
    # measured (seeds 0-4): NLL -0.96..-0.05 vs 1.70..3.08, RMSE ratio 0.61-0.72
    assert post_nll < prior_nll - 1.0 and post_rmse < 0.8 * prior_rmse
    obs, action, _ = ln._sequences(test)
    with torch.no_grad():
        out = ln.model(obs, action, torch.ones(obs.shape[:2], dtype=torch.bool))
    assert torch.all(out.worker_post.cu[1:] < out.worker_prior.cu[:-1])  # z_t⁺ tighter than z_t⁻


def test_learns_on_a_real_store(small_store):
    from tawm_data.resampling.resample import Dataset
    from tawm_data.resampling.sampling import DtSampler, SequenceSampler

    ds = Dataset.load(small_store)
    split = ds.split(seed=0, stratify=False)  # the split the thresholds below were measured on
    dt, steps = 0.0025, 20
    train = SequenceSampler(ds, split.train, steps, DtSampler.fixed(dt), batch_size=16, seed=0)
    val = SequenceSampler(ds, split.val, steps, DtSampler.fixed(dt), batch_size=64, seed=1).sample()
    mean, std = obs_normalisation(train.sample(256).obs)
    cfg = Mts3Config(**{**CFG, "window": 5}, seed=0)
    ln = Mts3Learner(cfg, ds.obs_dim, ds.action_dim, mean, std, "cpu")
    before = ln.evaluate(val)
    for _ in range(80):
        ln.update(train.sample())
    after = ln.evaluate(val)
    assert ln.train_dt == pytest.approx(dt)
    # measured (seeds 0-2): open-loop NLL 39.4-40.0 -> -0.3..7.7, RMSE 0.62-0.64 -> 0.34-0.35
    assert before["nll_open_loop"] - after["nll_open_loop"] > 20.0
    assert after["rmse_open_loop"] < 0.65 * before["rmse_open_loop"]
    m, v = ln.predict(val.obs[:10], val.action[:9], val.action[9:])
    assert m.shape == (11, 64, 39) and torch.isfinite(m).all() and torch.all(v > 0)

