"""The MTS3 network: a task (slow) SSM over windows of H steps above a worker (fast) SSM.

Equations in docs/mts3.md. Tensors are time-major (T, B, ...), observations already normalised;
step t conditions on o_t, applies a_t and predicts o_{t+1}.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from tawm_models.mts3 import gaussian as g
from tawm_models.mts3.config import Mts3Config
from tawm_models.mts3.gaussian import Belief
from tawm_models.mts3.nets import (
    BlockTransition,
    ControlNet,
    GaussianEncoder,
    ProcessNoise,
    SplitDecoder,
)


@dataclass
class Mts3Output:
    """What one pass produces; the beliefs are kept for inspection and tests."""

    mean: torch.Tensor  # (T, B, D): predicted normalised o_{t+1}
    var: torch.Tensor  # (T, B, D)
    worker_post: Belief  # (T, B, ·): z_t after conditioning on o_t
    worker_prior: Belief  # (T, B, ·): z_{t+1} predicted from z_t⁺, a_t and the window's task
    task_prior: Belief  # (K, B, ·): l_k before the window's observations
    task_post: Belief  # (K, B, ·): l_k after them


def window_slices(steps: int, h: int) -> list[slice]:
    """Consecutive windows of ``h`` steps; the last one may be shorter."""
    return [slice(s, min(s + h, steps)) for s in range(0, steps, h)]


class Mts3Model(nn.Module):
    """MTS3 with its observation normalisation (buffers, so they travel in the state dict)."""

    def __init__(self, cfg: Mts3Config, obs_dim: int, action_dim: int) -> None:
        super().__init__()
        self.cfg, m = cfg, cfg.latent_obs_dim
        lsd = 2 * m
        # worker (fast) SSM
        self.obs_encoder = GaussianEncoder(obs_dim, m, cfg.obs_encoder_hidden, cfg.encoder_out_norm)
        self.control = ControlNet(action_dim, lsd, cfg.control_hidden)
        self.A = BlockTransition(m, cfg.bandwidth, cfg.transition_identity)
        self.C = BlockTransition(m)
        self.Q = ProcessNoise(lsd, cfg.process_noise)
        self.decoder = SplitDecoder(m, obs_dim, cfg.decoder_hidden)
        # task (slow) SSM; the window encoders see o_t / a_t with the time embedding t/H
        self.abs_obs_encoder = GaussianEncoder(obs_dim + 1, m, cfg.abstract_encoder_hidden, cfg.encoder_out_norm)
        self.abs_act_encoder = GaussianEncoder(action_dim + 1, lsd, cfg.abstract_encoder_hidden, cfg.encoder_out_norm)
        self.X = BlockTransition(m, cfg.bandwidth, cfg.transition_identity)
        self.Y = BlockTransition(m)
        self.S = ProcessNoise(lsd, cfg.process_noise)
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))

    # -- normalisation
    def set_normalisation(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        std = torch.as_tensor(std, dtype=torch.float32)
        std = torch.where(std < self.cfg.min_obs_std, torch.ones_like(std), std)
        self.obs_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.obs_std.copy_(std)

    def normalise(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.obs_mean) / self.obs_std

    def denormalise(self, mean: torch.Tensor, var: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return mean * self.obs_std + self.obs_mean, var * self.obs_std**2

    # -- the two time scales
    def _time_embedding(self, steps: int, like: torch.Tensor) -> torch.Tensor:
        t = torch.arange(steps, device=like.device, dtype=like.dtype)
        return ((t % self.cfg.window) / self.cfg.window)[:, None, None].expand(steps, like.shape[1], 1)

    def _initial(self, batch: int, like: torch.Tensor) -> Belief:
        c = self.cfg
        return g.initial(batch, c.latent_obs_dim, c.initial_state_covar, c.initial_side_covar, like)

    def task_beliefs(self, obs: torch.Tensor, action: torch.Tensor, valid: torch.Tensor) -> tuple[Belief, Belief]:
        """Task SSM: update l_k on window k, predict l_{k+1}; returns (priors, posteriors), (K, B, ·)."""
        tau = self._time_embedding(obs.shape[0], obs)
        beta_w, beta_var = self.abs_obs_encoder(torch.cat([obs, tau], dim=-1))
        alpha_x, alpha_var = self.abs_act_encoder(torch.cat([action, tau], dim=-1))
        x_ops, y_ops, noise = self.X.operators(), self.Y.operators(), self.S()
        slices = window_slices(obs.shape[0], self.cfg.window)
        prior = self._initial(obs.shape[1], obs)
        priors, posts = [], []
        for k, sl in enumerate(slices):
            post = g.batch_update(prior, beta_w[sl], beta_var[sl], valid[sl])
            priors.append(prior)
            posts.append(post)
            if k + 1 < len(slices):
                nxt = slices[k + 1]
                alpha = g.diagonal(*g.bayesian_aggregation(alpha_x[nxt], alpha_var[nxt]))
                prior = g.linear_transform(x_ops, post) + g.linear_transform(y_ops, alpha) + noise
        return g.stack(priors), g.stack(posts)

    def worker_beliefs(self, obs: torch.Tensor, action: torch.Tensor, valid: torch.Tensor,
                       task_post: Belief) -> tuple[Belief, Belief]:
        """Worker SSM: update z_t on o_t, predict z_{t+1} = A z_t⁺ + b(a_t) + C l_k⁺; (posteriors, priors)."""
        w, w_var = self.obs_encoder(obs)
        control = self.control(action)  # b(a_t) for every step at once
        a_ops, c_ops, noise = self.A.operators(), self.C.operators(), self.Q()
        prior = self._initial(obs.shape[1], obs)
        posts, priors = [], []
        for k, sl in enumerate(window_slices(obs.shape[0], self.cfg.window)):
            task_k = Belief(*(x[k] for x in task_post))
            task_term = g.linear_transform(c_ops, task_k) + noise  # constant within the window
            for t in range(sl.start, sl.stop):
                post = g.kalman_update(prior, w[t], w_var[t], valid[t])
                pred = g.linear_transform(a_ops, post) + task_term
                prior = Belief(pred.mean + control[t], pred.cu, pred.cl, pred.cs)
                posts.append(post)
                priors.append(prior)
            if self.cfg.detach_between_windows:
                prior = prior.detach()
        return g.stack(posts), g.stack(priors)

    def forward(self, obs: torch.Tensor, action: torch.Tensor, valid: torch.Tensor) -> Mts3Output:
        """obs (T, B, D) normalised, action (T, B, A), valid (T, B) bool -> N(o_{t+1}) and every belief."""
        if not (obs.shape[:2] == action.shape[:2] == valid.shape):
            raise ValueError(f"obs {tuple(obs.shape)}, action {tuple(action.shape)} and valid "
                             f"{tuple(valid.shape)} must share (T, B)")
        task_prior, task_post = self.task_beliefs(obs, action, valid)
        worker_post, worker_prior = self.worker_beliefs(obs, action, valid, task_post)
        mean, var = self.decoder(worker_prior)
        return Mts3Output(mean, var, worker_post, worker_prior, task_prior, task_post)
