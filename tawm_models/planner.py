"""MPPI over a latent world model, as TD-MPC2 plans (Hansen et al., 2024, §3.3 and App. A).

The model is anything with the :class:`PlanningModel` protocol, each method taking the planning
step Δt in seconds. Several environments plan at once: model calls carry (E, N, ...) samples.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import torch

from tawm_data.common.errors import UserError


@dataclass(frozen=True)
class MPPIConfig:
    """MPPI settings; the defaults are TD-MPC2's."""

    iterations: int = 6
    """Rounds of sample → score → refit per plan."""
    num_samples: int = 512
    """Action sequences scored per round per environment."""
    num_elites: int = 64
    """Best sequences the Gaussian is refit to."""
    num_pi_trajs: int = 24
    """Sequences drawn from the policy prior."""
    horizon: int = 3
    """Planning steps, each ``plan_dt`` long."""
    min_std: float = 0.05
    """Lower clamp of the sampling std."""
    max_std: float = 2.0
    """Upper clamp of the sampling std, and its start value."""
    temperature: float = 0.5
    """Inverse temperature of the elite weights."""
    warm_start: bool = True
    """Start each plan's mean from the previous plan, shifted by the time elapsed."""
    prior_mean_traj: bool = False
    """Offline: the first policy trajectory follows the prior's mean (beyond TD-MPC2)."""
    prior_coef: float = 0.0
    """Offline: return minus prior_coef × squared distance to the prior's mean (0: off)."""
    value_penalty: float = 0.0
    """Offline: terminal value mean − value_penalty × std over Q heads (FOWM; 0: off)."""

    def check(self) -> None:
        if min(self.iterations, self.num_samples, self.num_elites, self.horizon) < 1 or self.num_pi_trajs < 0:
            raise UserError("MPPI needs iterations, num_samples, num_elites, horizon >= 1 and num_pi_trajs >= 0")
        if self.num_elites > self.num_samples or self.num_pi_trajs >= self.num_samples:
            raise UserError(f"MPPI needs num_elites ({self.num_elites}) <= num_samples ({self.num_samples}) and "
                            f"num_pi_trajs ({self.num_pi_trajs}) < num_samples")
        if not 0 < self.min_std <= self.max_std:
            raise UserError(f"MPPI needs 0 < min_std <= max_std (got {self.min_std}, {self.max_std})")
        if self.prior_mean_traj and self.num_pi_trajs < 1:
            raise UserError("--mppi.prior-mean-traj needs --mppi.num-pi-trajs >= 1")
        if self.prior_coef < 0:
            raise UserError(f"MPPI needs prior_coef >= 0 (got {self.prior_coef})")
        if self.value_penalty < 0:
            raise UserError(f"MPPI needs value_penalty >= 0 (got {self.value_penalty})")


class PlanningModel(Protocol):
    """What MPPI needs of a model; ``dt`` is the planning step (s), rewards and values (..., 1)."""

    action_dim: int
    discount: float
    """Per-step discount of the return (the value function's)."""
    time_aware: bool
    """Whether ``dt`` may differ from the control period."""

    def encode(self, obs: torch.Tensor) -> torch.Tensor: ...

    def dynamics(self, z: torch.Tensor, a: torch.Tensor, dt: float) -> torch.Tensor: ...

    def reward(self, z: torch.Tensor, a: torch.Tensor, dt: float, next_z: torch.Tensor) -> torch.Tensor:
        """Reward of holding ``a`` for ``dt`` from z; ``next_z`` is dynamics(z, a, dt), computed already."""

    def value(self, z: torch.Tensor, a: torch.Tensor, dt: float) -> torch.Tensor:
        """Terminal value Q(z, a) (TD-MPC2: the mean of two Q heads)."""

    def policy(self, z: torch.Tensor, dt: float, generator: torch.Generator | None) -> tuple[torch.Tensor, torch.Tensor]:
        """(a sample of the policy prior, its mean action), both in [-1, 1]."""

    # Optional: value_heads(z, a, dt) -> (num_q, ..., 1), every Q head's value (for value_penalty).


def warm_start_mean(prev: torch.Tensor, shift: float) -> torch.Tensor:
    """The previous plan's mean (E, H, A) shifted ``shift`` steps ahead, interpolated, zero-padded."""
    E, H, A = prev.shape
    whole, frac = int(shift), shift - int(shift)
    padded = torch.cat([prev, prev.new_zeros(E, whole + 2, A)], dim=1)
    lo = padded[:, whole : whole + H]
    return lo if frac < 1e-9 else torch.lerp(lo, padded[:, whole + 1 : whole + 1 + H], frac)


class MPPI:
    """Plans for ``n_envs`` environments at once, keeping each one's previous mean.

    ``plan_dt``: the planning step in seconds (time-aware models only), None for the control period.
    """

    def __init__(self, model: PlanningModel, cfg: MPPIConfig, n_envs: int = 1, seed: int = 0,
                 device: str | torch.device = "cpu", plan_dt: float | None = None) -> None:
        cfg.check()
        if plan_dt is not None and (plan_dt <= 0 or not model.time_aware):
            raise UserError("a planning step other than the control period needs a time-aware model and a "
                            "positive plan_dt: a fixed-Δt model has one step length")
        if cfg.value_penalty and not hasattr(model, "value_heads"):
            raise UserError(f"--mppi.value-penalty needs a model with every Q head's value; "
                            f"{type(model).__name__} has none: leave it at 0")
        self.model, self.cfg, self.n_envs, self.fixed_plan_dt = model, cfg, n_envs, plan_dt
        self.device = torch.device(device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        H, E, N, A = cfg.horizon, n_envs, cfg.num_samples, model.action_dim
        self._actions = torch.empty(H, E, N, A, device=self.device)
        self._noise = torch.empty(H, E, N - cfg.num_pi_trajs, A, device=self.device)
        self._prev_mean = torch.zeros(E, H, A, device=self.device)
        self._has_prev = torch.zeros(E, dtype=torch.bool, device=self.device)
        self._discounts: dict[float, list[float]] = {}  # per planning step: γ^t, t = 0..H
        self.last_latency_s = float("nan")

    def reset(self, envs: torch.Tensor | list[int] | None = None) -> None:
        """Forget the previous plan of ``envs`` (all when None)."""
        if envs is None:
            self._has_prev.zero_()
        else:
            self._has_prev[torch.as_tensor(envs, device=self.device, dtype=torch.long)] = False

    def plan_dt(self, control_dt: float) -> float:
        """The planning step used at control period ``control_dt``."""
        return self.fixed_plan_dt if self.fixed_plan_dt is not None else control_dt

    @torch.inference_mode()
    def plan(self, obs: torch.Tensor, control_dt: float) -> torch.Tensor:
        """Actions (E, A) for observations (E, obs_dim), acting every ``control_dt`` s."""
        start = time.perf_counter()
        cfg, model = self.cfg, self.model
        dt = self.plan_dt(control_dt)
        z = model.encode(obs.to(self.device, torch.float32))
        E, N, P, K = z.shape[0], cfg.num_samples, cfg.num_pi_trajs, cfg.num_elites
        if E != self.n_envs:
            raise ValueError(f"planner was built for {self.n_envs} environments, got {E} observations")
        actions = self._actions
        if P:
            actions[:, :, :P] = self._policy_trajectories(z, dt)
        mean = self._initial_mean(control_dt / dt)
        std = torch.full_like(mean, cfg.max_std)
        zs = z.unsqueeze(1).expand(E, N, z.shape[-1]).contiguous()
        for _ in range(cfg.iterations):
            torch.randn(self._noise.shape, generator=self.generator, device=self.device, out=self._noise)
            torch.addcmul(mean.unsqueeze(2), std.unsqueeze(2), self._noise, out=actions[:, :, P:])
            actions[:, :, P:].clamp_(-1.0, 1.0)
            value = self.estimate_value(zs, actions, dt).nan_to_num_(0.0)  # (E, N)
            elite_value, idx = torch.topk(value, K, dim=1)
            elite = actions.gather(2, idx[None, :, :, None].expand(cfg.horizon, E, K, actions.shape[-1]))
            score = torch.softmax(cfg.temperature * elite_value, dim=1)  # = exp(T(v - max)) / sum
            mean, std = self._refit(score, elite)
        choice = torch.multinomial(score, 1, generator=self.generator).squeeze(1)  # (E,)
        action = elite[0, torch.arange(E, device=self.device), choice]
        self._prev_mean.copy_(mean.transpose(0, 1))
        self._has_prev.fill_(True)
        self.last_latency_s = time.perf_counter() - start
        return action.clamp(-1.0, 1.0)

    def _policy_trajectories(self, z: torch.Tensor, dt: float) -> torch.Tensor:
        """(H, E, P, A) action sequences of the policy prior from z, through the model."""
        cfg, model = self.cfg, self.model
        zp = z.unsqueeze(1).expand(z.shape[0], cfg.num_pi_trajs, z.shape[-1])
        out = []
        for t in range(cfg.horizon):
            a, mean = model.policy(zp, dt, self.generator)
            if cfg.prior_mean_traj:
                a = torch.cat([mean[:, :1], a[:, 1:]], dim=1)
            out.append(a)
            if t < cfg.horizon - 1:
                zp = model.dynamics(zp, a, dt)
        return torch.stack(out)

    def _initial_mean(self, shift: float) -> torch.Tensor:
        """(H, E, A): zeros, or the previous plan moved ``shift`` plan steps ahead."""
        mean = torch.zeros(self.cfg.horizon, self.n_envs, self.model.action_dim, device=self.device)
        if self.cfg.warm_start and bool(self._has_prev.any()):
            moved = warm_start_mean(self._prev_mean, shift).transpose(0, 1)
            mean[:, self._has_prev] = moved[:, self._has_prev]
        return mean

    def _refit(self, score: torch.Tensor, elite: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Weighted mean and std (H, E, A) of elites (H, E, K, A) with weights (E, K), as TD-MPC2."""
        w = score.unsqueeze(0).unsqueeze(-1)  # (1, E, K, 1)
        norm = score.sum(1).view(1, -1, 1) + 1e-9
        mean = (w * elite).sum(2) / norm
        var = (w * (elite - mean.unsqueeze(2)).square()).sum(2) / norm
        return mean, var.sqrt_().clamp_(self.cfg.min_std, self.cfg.max_std)

    def _discounts_at(self, dt: float) -> list[float]:
        """γ^t of a planning step of ``dt``, from ``discount_at(dt)`` when the model has one."""
        if dt not in self._discounts:
            at = getattr(self.model, "discount_at", None)
            g = at(dt) if at is not None else self.model.discount
            self._discounts[dt] = [g**t for t in range(self.cfg.horizon + 1)]
        return self._discounts[dt]

    def estimate_value(self, z: torch.Tensor, actions: torch.Tensor, dt: float) -> torch.Tensor:
        """Discounted model return over the horizon plus the discounted terminal value, (E, N)."""
        model = self.model
        discounts = self._discounts_at(dt)
        G = None
        for t in range(actions.shape[0]):
            z_next = model.dynamics(z, actions[t], dt)
            r = model.reward(z, actions[t], dt, z_next)
            if self.cfg.prior_coef:
                _, mu = model.policy(z, dt, self.generator)
                r = r - self.cfg.prior_coef * (actions[t] - mu).square().mean(-1, keepdim=True)
            z = z_next
            G = r if G is None else G.add_(r, alpha=discounts[t])
        a, _ = model.policy(z, dt, self.generator)
        G.add_(self._terminal_value(z, a, dt), alpha=discounts[actions.shape[0]])
        return G.squeeze(-1)

    def _terminal_value(self, z: torch.Tensor, a: torch.Tensor, dt: float) -> torch.Tensor:
        if not self.cfg.value_penalty:
            return self.model.value(z, a, dt)
        heads = self.model.value_heads(z, a, dt)
        return heads.mean(0) - self.cfg.value_penalty * heads.std(0, correction=0)


def act_with_policy(model: PlanningModel, obs: torch.Tensor, control_dt: float) -> torch.Tensor:
    """The policy prior alone: its mean action (TD-MPC2's eval mode without planning)."""
    with torch.inference_mode():
        _, mean = model.policy(model.encode(obs.to(torch.float32)), control_dt, None)
        return mean
