"""TD-MPC2's losses and update on batches of sequences (Hansen et al., 2024, §3 and App. A).

Beyond TD-MPC2: a frame loss (frame_coef), Δt conditioning of every term for a time-aware model,
and the offline options of LearnerConfig (bc_coef, pi_ema, value_target dataset with expectile).
"""

from __future__ import annotations

import copy
import math

import torch
from torch import nn

from tawm_data.common.errors import UserError
from tawm_data.common.observation import FRAME, FRAME_DIM
from tawm_data.resampling.resample import STATIC_STD
from tawm_models.config import LearnerConfig, ModelConfig
from tawm_models.entropy import ENTROPY
from tawm_models.world_model import WorldModel


class RunningScale:
    """Polyak-averaged 5-95 % range of Q (>= 1): the policy loss divides Q by it."""

    def __init__(self, polyak: float, device: torch.device) -> None:
        self.polyak = polyak
        self.value = torch.ones((), device=device)
        self._q = torch.tensor([0.05, 0.95], device=device)

    def update(self, x: torch.Tensor) -> None:
        lo, hi = torch.quantile(x.detach().float().flatten(), self._q)
        self.value.lerp_(torch.clamp(hi - lo, min=1.0), self.polyak)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return x / self.value


def _adam(params, lr: float, device: torch.device, **kw) -> torch.optim.Adam:
    # The fused kernel (one pass over all tensors) exists on CPU and CUDA in torch >= 2.4.
    try:
        return torch.optim.Adam(params, lr=lr, fused=True, **kw)
    except (RuntimeError, TypeError):
        return torch.optim.Adam(params, lr=lr, foreach=True, **kw)


class TDMPC2Learner:
    """A world model and its optimisers: ``update(batch)`` trains, ``evaluate(batch)`` only scores.

    A batch (``tawm_data.resampling.resample.Batch``): obs (H+1, B, obs_dim), action (H, B, A),
    reward (H, B), dt (B,) seconds.
    """

    selection_metric = "model_loss"
    """Checkpoint-selection metric: the world-model loss without the (moving-target) value term."""

    def __init__(self, model_cfg: ModelConfig, cfg: LearnerConfig, obs_dim: int, action_dim: int,
                 time_aware: bool, train_dt: float | None = None, device: str | torch.device = "cpu") -> None:
        if cfg.horizon < 1:
            raise UserError(f"horizon must be at least 1 (got {cfg.horizon})")
        if cfg.value_target == "dataset" and cfg.horizon < 2:
            raise UserError("--learner.value-target dataset needs --learner.horizon >= 2 (the target uses the next "
                            "dataset action in the sequence)")
        if not 0.0 < cfg.expectile < 1.0 or cfg.bc_coef < 0 or not 0.0 <= cfg.pi_ema < 1.0:
            raise UserError(f"need 0 < --learner.expectile < 1, --learner.bc-coef >= 0 and 0 <= --learner.pi-ema < 1 "
                            f"(got {cfg.expectile}, {cfg.bc_coef}, {cfg.pi_ema})")
        weights = {"consistency-coef": cfg.consistency_coef, "consistency-dt-power": cfg.consistency_dt_power,
                   "reward-coef": cfg.reward_coef, "value-coef": cfg.value_coef, "frame-coef": cfg.frame_coef}
        bad = [f"--learner.{k} {v}" for k, v in weights.items() if not (math.isfinite(v) and v >= 0)]
        if bad:
            raise UserError(f"loss weights must be finite and >= 0 (got {', '.join(bad)})")
        self.cfg, self.device = cfg, torch.device(device)
        self.model = WorldModel(model_cfg, obs_dim, action_dim, time_aware, train_dt).to(self.device)
        m = self.model
        # --learner.frame-coef's decoder: the learner's, not the model's
        self.decoder = nn.Linear(m.cfg.latent_dim, FRAME_DIM).to(self.device) if cfg.frame_coef > 0 else None
        # its targets' scale: the mean per-dimension variance of the training batches so far
        self.frame_var, self.frame_batches = torch.zeros(FRAME_DIM, device=self.device), 0
        self.optim = _adam([
            {"params": list(m._encoder.parameters()), "lr": cfg.lr * cfg.enc_lr_scale},
            {"params": [*m._dynamics.parameters(), *m._reward.parameters(), *m._Qs.parameters(),
                        *(self.decoder.parameters() if self.decoder is not None else ())]},
        ], cfg.lr, self.device)
        self.pi_optim = _adam(list(m._pi.parameters()), cfg.lr, self.device, eps=1e-5)
        self._wm_params = [p for g in self.optim.param_groups for p in g["params"]]
        self._pi_ema = copy.deepcopy(m._pi).requires_grad_(False) if cfg.pi_ema > 0 else None
        self.scale = RunningScale(cfg.polyak, self.device)
        self.rho = cfg.rho ** torch.arange(cfg.horizon + 1, device=self.device, dtype=torch.float32)
        self.updates = 0

    # -- the protocol the trainer relies on
    @property
    def time_aware(self) -> bool:
        return self.model.time_aware

    @property
    def horizon(self) -> int:
        return self.cfg.horizon

    def _unpack(self, batch) -> tuple[torch.Tensor, ...]:
        obs = batch.obs.to(self.device, non_blocking=True)
        action = batch.action.to(self.device, non_blocking=True)
        reward = self._reward(batch).to(self.device, non_blocking=True).unsqueeze(-1)
        dt = batch.dt.to(self.device, non_blocking=True)
        self._gamma = self._discount(dt)
        if action.shape[0] != self.cfg.horizon:
            raise UserError(f"batch horizon {action.shape[0]} != the learner's horizon {self.cfg.horizon}")
        if not self.time_aware:
            self.model.check_dt(dt)  # once per batch; the model then runs without Δt
            dt = None
        return obs, action, reward, dt

    def _reward(self, batch) -> torch.Tensor:
        """(H, B) rewards by --learner.reward: the window's end reward, or ∫ r dt / Δt_ref."""
        if self.cfg.reward == "end":
            return batch.reward
        if getattr(batch, "reward_integral", None) is None:
            raise UserError("--learner.reward integrated needs batches with reward_integral (tawm_data.resampling.resample.Batch)")
        return batch.reward_integral / self.cfg.dt_ref

    def _discount(self, dt: torch.Tensor) -> float | torch.Tensor:
        """The TD target's discount, (B, 1): per step, or discount^(Δt/Δt_ref) per second."""
        if self.cfg.discount_per == "step":
            return self.cfg.discount
        return (self.cfg.discount ** (dt.double() / self.cfg.dt_ref)).float().unsqueeze(-1)

    def _losses(self, obs, action, reward, dt, generator=None) -> dict[str, torch.Tensor]:
        """The world-model losses of one batch (differentiable), and the rolled-out latents."""
        m, cfg = self.model, self.cfg
        H = action.shape[0]
        w = self.rho[:H]
        with torch.no_grad():
            next_z = m.encode(obs[1:])
            td = self._td_target(next_z, action, reward, dt, generator)
        z = m.encode(obs[0])
        zs = [z]
        for t in range(H):
            z = m.dynamics(z, action[t], dt)
            zs.append(z)
        zs_all = torch.stack(zs)
        step_consistency = self._consistency(zs_all[1:], next_z, dt)
        qs = m.Q(zs_all[:-1], action, dt, "all")
        reward_logits = m.reward(zs_all[:-1], action, dt, next_z=zs_all[1:])
        reward_ce = m.two_hot.cross_entropy(reward_logits, reward).mean(dim=(1, 2))
        T = td.shape[0]  # H, or H - 1 with the in-sample target (no dataset action after the last step)
        value_ce = (m.two_hot.cross_entropy(qs[:, :T], td) * self._expectile_weight(qs[:, :T], td)).mean(dim=(2, 3))
        out = {
            "consistency": (step_consistency * w).sum() / H,
            "reward": (reward_ce * w).sum() / H,
            "value": (value_ce * w[:T]).sum() / (T * qs.shape[0]),
        }
        out["model_loss"] = cfg.consistency_coef * out["consistency"] + cfg.reward_coef * out["reward"]
        if self.decoder is not None:
            out["frame"] = self._frame_loss(zs_all, obs)
            out["model_loss"] = out["model_loss"] + cfg.frame_coef * out["frame"]
        out["total"] = out["model_loss"] + cfg.value_coef * out["value"]
        out["_zs"], out["_step_consistency"], out["_next_z"] = zs_all, step_consistency, next_z
        out["_reward_logits"] = reward_logits
        return out

    def _frame_loss(self, zs: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """rho-weighted squared frame error per dimension in units of the training batches' std.

        Static dimensions (std < STATIC_STD) are left out; a batch's own std made the loss diverge.
        """
        frame = obs[..., FRAME]
        std = self._frame_std(frame)
        keep = std >= STATIC_STD
        err = ((self.decoder(zs) - frame)[..., keep] / std[keep]).square().mean(dim=(1, 2))
        return (err * self.rho[: len(err)]).sum() / len(err)

    def _frame_std(self, frame: torch.Tensor) -> torch.Tensor:
        """The frame loss's per-dimension scale: the running mean of training batches' variances."""
        var = frame.detach().reshape(-1, FRAME_DIM).var(dim=0)
        if self.model.training:
            self.frame_batches += 1
            self.frame_var += (var - self.frame_var) / self.frame_batches
        return (self.frame_var if self.frame_batches else var).sqrt()

    def _consistency(self, pred: torch.Tensor, target: torch.Tensor, dt: torch.Tensor | None) -> torch.Tensor:
        """(H,) mean squared latent error per rollout step, samples weighted by (1/Δt)^p (mean weight 1)."""
        err = (pred - target).square().mean(dim=2)
        if dt is None or self.cfg.consistency_dt_power == 0:
            return err.mean(dim=1)
        w = dt.reshape(-1).double().pow(-self.cfg.consistency_dt_power)
        return (err * (w / w.mean()).to(err.dtype)).mean(dim=1)

    def _td_target(self, next_z, action, reward, dt, generator) -> torch.Tensor:
        """r_t + γ Q̄(z_{t+1}, a'), a' from the prior (TD-MPC2) or the dataset's a_{t+1} (value_target dataset)."""
        m, cfg = self.model, self.cfg
        if cfg.value_target == "dataset":
            next_z, next_a, reward = next_z[:-1], action[1:], reward[:-1]
        else:
            next_a, _ = m.pi(next_z, dt, generator=generator)
        return reward + self._gamma * m.Q(next_z, next_a, dt, "min", target=True, generator=generator)

    def _expectile_weight(self, q_logits: torch.Tensor, td: torch.Tensor) -> torch.Tensor:
        """IQL's asymmetric weight 2·|τ - 1(td < Q)| per head and sample (1 everywhere at τ = 0.5)."""
        tau = self.cfg.expectile
        if tau == 0.5:
            return torch.ones((), device=td.device)
        q = self.model.two_hot.decode(q_logits).detach()
        return 2.0 * torch.where(td.unsqueeze(0) < q, 1.0 - tau, tau)

    def update(self, batch) -> dict[str, float]:
        """One TD-MPC2 update (world model, then policy prior, then target Q)."""
        obs, action, reward, dt = self._unpack(batch)
        self.model.train()
        losses = self._losses(obs, action, reward, dt)
        self.optim.zero_grad(set_to_none=True)
        losses["total"].backward()
        grad_norm = nn.utils.clip_grad_norm_(self._wm_params, self.cfg.grad_clip_norm, foreach=True)
        self.optim.step()
        pi = self._update_pi(losses["_zs"].detach(), dt, action)
        self.model.soft_update_target_Q(self.cfg.polyak)
        self.updates += 1
        out = {k: float(v.detach()) for k, v in losses.items() if not k.startswith("_")}
        out.update(grad_norm=float(grad_norm), **pi)
        return out

    def _update_pi(self, zs: torch.Tensor, dt, data_action: torch.Tensor) -> dict[str, float]:
        m, cfg = self.model, self.cfg
        action, info = m.pi(zs, dt)
        q = m.Q(zs, action, dt, "avg", detach=True)
        self.scale.update(q[0])
        q = self.scale(q)
        entropy = ENTROPY[cfg.entropy](info)
        loss = (-(cfg.entropy_coef * entropy + q).mean(dim=(1, 2)) * self.rho[: zs.shape[0]]).mean()
        # TD3+BC (Fujimoto & Gu, 2021); Q is O(1) through the running scale, so bc_coef is the trade-off.
        bc = self._bc(info["mu"], data_action)
        loss = loss + cfg.bc_coef * bc
        self.pi_optim.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(m._pi.parameters(), cfg.grad_clip_norm, foreach=True)
        self.pi_optim.step()
        if self._pi_ema is not None:
            torch._foreach_lerp_(list(self._pi_ema.parameters()), list(m._pi.parameters()), cfg.pi_ema)
        return {"pi": float(loss.detach()), "pi_scale": float(self.scale.value),
                "entropy": float(entropy.detach().mean()), "bc": float(bc.detach())}

    def _bc(self, mu: torch.Tensor, data_action: torch.Tensor) -> torch.Tensor:
        """rho-weighted mean squared distance of the prior's mean actions from the data's."""
        H = data_action.shape[0]
        return ((mu[:H] - data_action).square().mean(dim=(1, 2)) * self.rho[:H]).mean()

    @torch.no_grad()
    def evaluate(self, batch, seed: int = 0) -> dict[str, float]:
        """The world-model losses on a batch in eval mode, training nothing; seeded TD-target samples."""
        obs, action, reward, dt = self._unpack(batch)
        was_training = self.model.training
        self.model.eval()
        gen = torch.Generator(device=self.device).manual_seed(seed)
        losses = self._losses(obs, action, reward, dt, generator=gen)
        out = {k: float(v) for k, v in losses.items() if not k.startswith("_")}
        out.update({f"consistency_t{t + 1}": float(v) for t, v in enumerate(losses["_step_consistency"])})
        out.update(self._scores(losses, reward))
        # the prior's held-out BC error is logged, not selected by (docs/decisions.md, pi_ema)
        out["bc"] = float(self._bc(self.model.pi(losses["_zs"][: action.shape[0]], dt, generator=gen)[1]["mu"], action))
        self.model.train(was_training)
        return out

    def _scores(self, losses: dict, reward: torch.Tensor) -> dict[str, float]:
        """Collapse-proof scores: consistency error vs the targets' spread and vs each step's own
        change (1 = no better than the mean / standing still), and the reward R²."""
        target, pred = losses["_next_z"], losses["_zs"][1:]
        error = (pred - target).square().mean()
        spread = (target - target.mean(dim=1, keepdim=True)).square().mean()
        before = torch.cat([losses["_zs"][:1], target[:-1]])  # the encoded latent each step starts from
        change = (target - before).square().mean()
        r_hat = self.model.two_hot.decode(losses["_reward_logits"])
        r2 = 1.0 - (r_hat - reward).square().mean() / (reward - reward.mean()).square().mean().clamp_min(1e-12)
        return {"consistency_vs_spread": float(error / spread.clamp_min(1e-12)),
                "consistency_vs_step": float(error / change.clamp_min(1e-12)), "reward_r2": float(r2)}

    def state_dict(self) -> dict:
        """With --learner.pi-ema the prior is the average; ``pi_online`` the weights training continues."""
        model = self.model.state_dict()
        out = {"optim": self.optim.state_dict(), "pi_optim": self.pi_optim.state_dict(),
               "scale": self.scale.value.clone(), "updates": self.updates}
        if self.decoder is not None:
            out["decoder"] = {k: v.clone() for k, v in self.decoder.state_dict().items()}
            out["frame_var"], out["frame_batches"] = self.frame_var.clone(), self.frame_batches
        if self._pi_ema is not None:
            model.update({f"_pi.{k}": v.clone() for k, v in self._pi_ema.state_dict().items()})
            out["pi_online"] = {k: v.clone() for k, v in self.model._pi.state_dict().items()}
        return {"model": model, **out}

    def load_state_dict(self, state: dict) -> None:
        self.model.load_state_dict(state["model"])
        if self.decoder is not None:
            if "decoder" not in state:
                raise UserError("this checkpoint was trained without --learner.frame-coef: resume it with the same options")
            self.decoder.load_state_dict(state["decoder"])
            self.frame_var.copy_(state["frame_var"])
            self.frame_batches = int(state["frame_batches"])
        if self._pi_ema is not None:
            if "pi_online" not in state:
                raise UserError("this checkpoint was trained without --learner.pi-ema: resume it with the same options")
            self._pi_ema.load_state_dict(self.model._pi.state_dict())
            self.model._pi.load_state_dict(state["pi_online"])
        # Optimizer.load_state_dict keeps the given tensors: copy, or another learner's state is shared.
        self.optim.load_state_dict(copy.deepcopy(state["optim"]))
        self.pi_optim.load_state_dict(copy.deepcopy(state["pi_optim"]))
        self.scale.value.copy_(state["scale"])
        self.updates = int(state["updates"])

    @classmethod
    def from_train_config(cls, kind: str, cfg, obs_dim: int, action_dim: int, device) -> TDMPC2Learner:
        """The registry's constructor: ``tawm`` is time-aware, ``fixed`` trains at cfg.dt.fixed."""
        time_aware = kind == "tawm"
        return cls(cfg.arch, cfg.learner, obs_dim, action_dim, time_aware,
                   None if time_aware else cfg.dt.fixed, device)
