"""One TD-MPC2-style world model whose Δt-conditioning is a switch (paper §4.1, docs/design.md §6).

``time_aware=False`` is the fixed-Δt baseline z' = D(z, a); ``time_aware=True`` integrates
z' = z + d(z, a, Δt)·τ(Δt) (tawm_models.time) and gives reward, Q and policy Δt as an input.
Methods take any leading shape; ``dt`` (seconds) broadcasts against it, e.g. (B,) for (B, L).
"""

from __future__ import annotations

import copy
import functools

import torch
from torch import nn

from tawm_data.common.errors import UserError
from tawm_data.common.units import format_ms
from tawm_models.activations import SimNorm, simnorm
from tawm_models.config import ModelConfig
from tawm_models.layers import LOG_2PI, EnsembleMLP, TwoHot, init_weights, mlp, param_count
from tawm_models.time import DT_INPUT, INTEGRATORS, TAU


def _step_authors(z: torch.Tensor, k: torch.Tensor, s: torch.Tensor, group: int) -> torch.Tensor:
    """z + s·k: the authors' update; with SimNorm'd k each group of the result sums to 1 + s."""
    return torch.addcmul(z, k, s)


def _step_renorm(z: torch.Tensor, k: torch.Tensor, s: torch.Tensor, group: int) -> torch.Tensor:
    """(z + s·k)/(1 + s): renormalised onto the simplex, exactly z at s = 0."""
    return torch.addcmul(z, k, s) / (1.0 + s)


_LOG_FLOOR = 1e-30


def _step_exp(z: torch.Tensor, k: torch.Tensor, s: torch.Tensor, group: int) -> torch.Tensor:
    """SimNorm(log z + s·k): z'_i ∝ z_i·exp(s·k_i), k a raw log-rate; exactly z at s = 0."""
    moved = simnorm(torch.addcmul(torch.log(z.clamp_min(_LOG_FLOOR)), k, s), group)
    return torch.where(s == 0, z, moved)  # softmax(log z) is z only up to rounding


LATENT_NORMS = {"authors": _step_authors, "renorm": _step_renorm, "exp": _step_exp}
"""How a step moves z along slope k by s (ModelConfig.latent_norm), given the SimNorm group size."""


class WorldModel(nn.Module):
    """TD-MPC2's implicit world model with an optional time-aware switch."""

    def __init__(self, cfg: ModelConfig, obs_dim: int, action_dim: int, time_aware: bool,
                 train_dt: float | None = None) -> None:
        super().__init__()
        cfg = cfg.resolved()
        if cfg.latent_dim % cfg.simnorm_dim or cfg.num_q < 2:
            raise UserError(f"latent_dim ({cfg.latent_dim}) must be a multiple of simnorm_dim ({cfg.simnorm_dim}) "
                            f"and num_q ({cfg.num_q}) at least 2")
        if not time_aware and train_dt is None:
            raise UserError("a fixed-Δt model needs the Δt it is trained on (train_dt)")
        self.cfg, self.obs_dim, self.action_dim = cfg, obs_dim, action_dim
        self.time_aware = time_aware
        self.train_dt = None if time_aware else float(train_dt)
        lat, hid, extra = cfg.latent_dim, 2 * [cfg.mlp_dim], int(time_aware)
        self._encoder = mlp(obs_dim, max(cfg.num_enc_layers - 1, 1) * [cfg.enc_dim], lat, SimNorm(cfg.simnorm_dim))
        # With the exp step d's output is a log-rate, not a simplex point (see _step_exp).
        d_act = None if time_aware and cfg.latent_norm == "exp" else SimNorm(cfg.simnorm_dim)
        self._dynamics = mlp(lat + action_dim + extra, hid, lat, d_act)
        self._reward = mlp(lat + (action_dim if cfg.reward_input == "latent-action" else 0) + extra, hid, cfg.num_bins)
        self._pi = mlp(lat + extra, hid, 2 * action_dim)
        self._Qs = EnsembleMLP(cfg.num_q, lat + action_dim + extra, hid, cfg.num_bins, dropout=cfg.dropout)
        self.apply(init_weights)
        with torch.no_grad():  # TD-MPC2 starts reward and Q predictions at zero
            self._reward[-1].weight.zero_()
            self._Qs.out_weight.zero_()
        self._target_Qs = copy.deepcopy(self._Qs).requires_grad_(False)
        self.two_hot = TwoHot(cfg.num_bins, cfg.vmin, cfg.vmax)
        self._tau, self._dt_input = TAU[cfg.tau], DT_INPUT[cfg.dt_input]
        if cfg.dt_unit == "paper":  # the authors' time variable: MuJoCo's timestep, a tenth of the period
            tau, feat = self._tau, self._dt_input
            self._tau, self._dt_input = (lambda t: tau(0.1 * t)), (lambda t: feat(0.1 * t))
        self._integrate = INTEGRATORS[cfg.integrator]
        self._step = functools.partial(LATENT_NORMS[cfg.latent_norm], group=cfg.simnorm_dim)

    # -- bookkeeping
    @property
    def kind(self) -> str:
        return "tawm" if self.time_aware else "fixed"

    @property
    def total_params(self) -> int:
        """Trainable parameters (target Q excluded), as TD-MPC2 reports them."""
        return param_count(self)

    def train(self, mode: bool = True) -> WorldModel:
        super().train(mode)
        self._target_Qs.train(False)  # target heads never use dropout
        return self

    @torch.no_grad()
    def soft_update_target_Q(self, polyak: float) -> None:
        """Polyak averaging: target <- target + polyak·(online − target)."""
        torch._foreach_lerp_(list(self._target_Qs.parameters()), list(self._Qs.parameters()), polyak)

    # -- Δt handling
    def check_dt(self, dt) -> None:
        """A fixed-Δt model refuses a Δt other than the one it was trained on (None is fine)."""
        if self.time_aware or dt is None:
            return
        dt = torch.as_tensor(dt)
        if dt.numel() and float((dt.double() - self.train_dt).abs().max()) > 1e-7:
            raise UserError(
                f"this fixed-Δt model was trained at Δt = {format_ms(self.train_dt)} and cannot take "
                f"Δt = {format_ms(float(dt.reshape(-1)[0]))}: pass dt=None, or apply it round(Δt/Δt_train) "
                "times per step (the adjusted mode)")

    def _dt_column(self, dt, like: torch.Tensor) -> torch.Tensor:
        """Δt as a (..., 1) tensor broadcastable against ``like`` (..., F)."""
        if dt is None:
            raise UserError("a time-aware model needs Δt (seconds) for dynamics, reward, Q and policy")
        dt = torch.as_tensor(dt, dtype=like.dtype, device=like.device)
        return dt.reshape(1) if dt.ndim == 0 else dt.unsqueeze(-1)

    def _with_dt(self, parts: list[torch.Tensor], dt) -> torch.Tensor:
        """Concatenate inputs, appending the Δt feature when time-aware."""
        if self.time_aware:
            feat = self._dt_input(self._dt_column(dt, parts[0]))
            parts = [*parts, feat.expand(*parts[0].shape[:-1], 1)]
        else:
            self.check_dt(dt)
        return torch.cat(parts, dim=-1)

    # -- components
    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """h(s): (..., obs_dim) -> (..., latent_dim), each group of simnorm_dim on a simplex."""
        return self._encoder(obs)

    def dynamics(self, z: torch.Tensor, a: torch.Tensor, dt=None) -> torch.Tensor:
        """Next latent after holding ``a`` for Δt: D(z, a), or the integrated time-aware step."""
        if not self.time_aware:
            self.check_dt(dt)
            return self._dynamics(torch.cat([z, a], dim=-1))
        t = self._dt_column(dt, z)
        lead = z.shape[:-1]

        def d(x: torch.Tensor, t_in: torch.Tensor) -> torch.Tensor:
            return self._dynamics(torch.cat([x, a, self._dt_input(t_in).expand(*lead, 1)], dim=-1))

        def d_pair(x: torch.Tensor, t1: torch.Tensor, t2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            xa = torch.cat([x, a], dim=-1)
            both = torch.stack([torch.cat([xa, self._dt_input(tt).expand(*lead, 1)], dim=-1) for tt in (t1, t2)])
            out = self._dynamics(both)
            return out[0], out[1]

        return self._integrate(d, d_pair, z, t, self._tau(t), self._tau(0.5 * t), self._step)

    next = dynamics  # TD-MPC2's name

    def reward(self, z: torch.Tensor, a: torch.Tensor, dt=None, next_z: torch.Tensor | None = None) -> torch.Tensor:
        """Reward logits (..., num_bins) of holding ``a`` for Δt from z; a next-latent head reads ``next_z``."""
        if self.cfg.reward_input == "latent-action":
            return self._reward(self._with_dt([z, a], dt))
        if next_z is None:
            next_z = self.dynamics(z, a, dt)
        return self._reward(self._with_dt([next_z], dt))

    def predict_reward(self, z: torch.Tensor, a: torch.Tensor, dt=None, next_z: torch.Tensor | None = None) -> torch.Tensor:
        """Expected reward (..., 1) of holding ``a`` for Δt from z."""
        return self.two_hot.decode(self.reward(z, a, dt, next_z))

    def pi(self, z: torch.Tensor, dt=None, generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict]:
        """Sample the tanh-squashed Gaussian prior: (action, info with mu, log_std, log_prob, entropy, ...)."""
        x = self._with_dt([z], dt) if self.time_aware else z
        mu, log_std = self._pi(x).chunk(2, dim=-1)
        cfg = self.cfg
        log_std = cfg.log_std_min + 0.5 * (cfg.log_std_max - cfg.log_std_min) * (torch.tanh(log_std) + 1.0)
        eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
        raw = mu + eps * log_std.exp()
        residual = (-0.5 * eps.square() - log_std).sum(-1, keepdim=True)
        action = torch.tanh(raw)
        # Change of variables through tanh (the 1e-6 keeps log finite at |a| = 1).
        log_det = torch.log(torch.relu(1.0 - action.square()) + 1e-6).sum(-1, keepdim=True)
        log_prob = residual - 0.5 * LOG_2PI * mu.shape[-1] - log_det
        return action, {"mu": torch.tanh(mu), "log_std": log_std, "log_prob": log_prob, "entropy": -log_prob,
                        "residual": residual, "log_det_tanh": log_det, "action_dim": mu.shape[-1]}

    def Q(self, z: torch.Tensor, a: torch.Tensor, dt=None, return_type: str = "min", target: bool = False,
          detach: bool = False, generator: torch.Generator | None = None) -> torch.Tensor:
        """Q: ``all`` every head's logits, ``min``/``avg`` of two random heads (..., 1); ``target``: Polyak heads."""
        if return_type not in ("min", "avg", "all"):
            raise ValueError(f"return_type must be min, avg or all (got {return_type!r})")
        x = self._with_dt([z, a], dt)
        net = self._target_Qs if target else self._Qs
        if return_type == "all":
            return net(x, detach=detach)
        n = self.cfg.num_q
        # With two heads the pair is both (min and mean are symmetric): skip the gather.
        heads = None if n == 2 else torch.randperm(n, generator=generator, device=x.device)[:2]
        q = self.two_hot.decode(net(x, heads, detach))
        return q.min(0).values if return_type == "min" else q.mean(0)
