"""Training, evaluation and open-loop prediction of MTS3 on time-major batches at one Δt.

Batches carry ``obs`` (L+1, B, D), ``action`` (L, B, A) and ``dt`` (B,)
(``tawm_data.resampling.resample.Batch``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, replace
from typing import Any

import torch

from tawm_models.mts3.config import Mts3Config
from tawm_models.mts3.model import Mts3Model

LOG_2PI = math.log(2.0 * math.pi)


def gaussian_nll(target: torch.Tensor, mean: torch.Tensor, var: torch.Tensor) -> torch.Tensor:
    """Authors' loss: NLL summed over observation dimensions, averaged over steps and samples."""
    per_dim = 0.5 * (torch.log(var) + LOG_2PI + (target - mean) ** 2 / var)
    return per_dim.sum(-1).mean()


def resolve_device(device: str | torch.device) -> torch.device:
    if str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


class Mts3Learner:
    """MTS3 with its optimiser, training masks and normalisation, behind the trainer's protocol."""

    time_aware = False  # one fixed Δt: the trainer must give it sequences at --dt.fixed only

    def __init__(self, cfg: Mts3Config, obs_dim: int, action_dim: int, obs_mean, obs_std,
                 device: str | torch.device = "cpu") -> None:
        self.cfg, self.obs_dim, self.action_dim = cfg, obs_dim, action_dim
        self.device = resolve_device(device)
        with torch.random.fork_rng(devices=[]):  # seeded init without touching the global stream
            torch.manual_seed(cfg.seed)
            self.model = Mts3Model(cfg, obs_dim, action_dim)
        self.model.set_normalisation(torch.as_tensor(obs_mean), torch.as_tensor(obs_std))
        self.model.to(self.device)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=cfg.lr)
        self.mask_rng = torch.Generator().manual_seed(cfg.seed + 1)  # CPU: masks are drawn there
        self.train_dt: float | None = None
        self.steps = 0

    # -- the trainer's registry protocol (tawm_models.registry)
    @classmethod
    def from_train_config(cls, kind: str, cfg: Any, obs_dim: int, action_dim: int,
                          device: str | torch.device) -> Mts3Learner:
        """A learner for ``--model mts3``: ``cfg.mts3`` at ``cfg.dt.fixed``; identity normalisation until fit."""
        mts3 = replace(cfg.mts3, seed=cfg.seed + cfg.mts3.seed)
        learner = cls(mts3, obs_dim, action_dim, torch.zeros(obs_dim), torch.ones(obs_dim), device)
        learner.train_dt = float(cfg.dt.fixed)  # every batch is checked against it from the first on
        learner._check_val = cfg.val_batches > 0
        return learner

    def fit_to_data(self, ds: Any, split: Any) -> None:
        """Refuse a store without :attr:`horizon`-step sequences at Δt_train; normalise by the training split."""
        from tawm_models.mts3.data import check_sequences, training_normalisation

        if self.train_dt is None:
            raise ValueError("fit_to_data needs train_dt (from_train_config sets it)")
        parts = [("training", split.train)] + ([("validation", split.val)] if getattr(self, "_check_val", True) else [])
        for what, episodes in parts:
            check_sequences(ds, self.train_dt, self.horizon, episodes, what, self.cfg.window)
        mean, std = training_normalisation(ds, ds.k_of(self.train_dt), split.train)
        self.model.set_normalisation(mean, std)

    def model_info(self) -> dict[str, Any]:
        """The checkpoint's ``model`` entry (no ``arch`` key: TD-MPC2 loaders refuse it by name)."""
        return {"mts3": asdict(self.cfg), "train_dt": self.train_dt, "window": self.cfg.window,
                "params": sum(p.numel() for p in self.model.parameters())}

    @property
    def selection_metric(self) -> str:
        """Checkpoint-selection metric: held-out open-loop NLL after 2·H observations (docs/decisions.md).

The one-step NLL when sequences are too short.
"""
        return "nll_open_loop" if self.horizon > 2 * self.cfg.window else "nll"

    @property
    def horizon(self) -> int:
        """Steps L of the training sequences (obs has L+1): window · sequence_windows."""
        return self.cfg.window * self.cfg.sequence_windows

    # -- inputs
    def _check_dt(self, batch: Any) -> None:
        """MTS3 has no Δt input: every batch must be at the one Δt it was trained on."""
        dt = getattr(batch, "dt", None)
        if dt is None:
            return
        dt = torch.as_tensor(dt, dtype=torch.float64)
        lo, hi = float(dt.min()), float(dt.max())
        if hi - lo > 1e-9 * max(hi, 1.0):
            raise ValueError(f"MTS3 trains at one fixed Δt; this batch mixes {lo * 1e3:g} to {hi * 1e3:g} ms")
        if self.train_dt is None:
            self.train_dt = lo
        elif abs(lo - self.train_dt) > 1e-6 * self.train_dt:
            raise ValueError(f"MTS3 was trained at Δt = {self.train_dt * 1e3:g} ms, got a batch at {lo * 1e3:g} ms")

    def _sequences(self, batch: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(inputs o_0..o_{L-1}, actions a_0..a_{L-1}, targets o_1..o_L), normalised, on device."""
        obs = self.model.normalise(batch.obs.to(self.device, torch.float32))
        action = batch.action.to(self.device, torch.float32)
        if obs.shape[0] != action.shape[0] + 1 or obs.shape[1] != action.shape[1]:
            raise ValueError(f"need obs (L+1, B, D) and action (L, B, A), got {tuple(obs.shape)}, {tuple(action.shape)}")
        return obs[:-1], action, obs[1:]

    def window_mask_rate(self, update: int | None = None) -> float:
        """The window-mask curriculum's upper end r at ``update`` (the authors' task_imp, in updates)."""
        c = self.cfg
        if c.window_mask_every == 0:
            return c.window_mask_max
        u = self.steps if update is None else update
        return min(c.window_mask_max, c.window_mask_start + c.window_mask_step * (u // c.window_mask_every))

    def training_mask(self, steps: int, batch: int, gen: torch.Generator | None = None,
                      max_rate: float | None = None) -> torch.Tensor:
        """(steps, batch) bool mask: single observations and whole windows (window 0 always shown)."""
        c, gen = self.cfg, gen or self.mask_rng
        shown = torch.rand(steps, batch, generator=gen) >= c.obs_mask_rate
        n_windows = -(-steps // c.window)
        rate = float(torch.rand((), generator=gen)) * (self.window_mask_rate() if max_rate is None else max_rate)
        window_shown = torch.rand(n_windows, batch, generator=gen) >= rate
        window_shown[0] = True
        shown &= window_shown.repeat_interleave(c.window, dim=0)[:steps]
        return shown.to(self.device)

    # -- protocol
    def update(self, batch: Any) -> dict[str, float]:
        """One Adam step on the masked-imputation NLL (authors' training objective)."""
        self._check_dt(batch)
        self.model.train()
        obs, action, target = self._sequences(batch)
        valid = self.training_mask(obs.shape[0], obs.shape[1])
        out = self.model(obs, action, valid)
        loss = gaussian_nll(target, out.mean, out.var)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        clip = self.cfg.grad_clip if self.cfg.grad_clip > 0 else float("inf")
        grad_norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), clip)
        self.optimizer.step()
        self.steps += 1
        with torch.no_grad():
            rmse = torch.sqrt(((out.mean - target) ** 2).mean())
        return {"loss": float(loss.detach()), "rmse": float(rmse), "grad_norm": float(grad_norm),
                "shown": float(valid.float().mean())}

    @torch.no_grad()
    def evaluate(self, batch: Any) -> dict[str, float]:
        """NLL and RMSE (normalised units): ``loss`` (fixed-seed masks), one-step and ``*_open_loop``."""
        self._check_dt(batch)
        self.model.eval()
        obs, action, target = self._sequences(batch)
        fixed = torch.Generator().manual_seed(self.cfg.seed + 2)
        masked = self.model(obs, action, self.training_mask(obs.shape[0], obs.shape[1], fixed, self.cfg.window_mask_max))
        out = self.model(obs, action, torch.ones(obs.shape[:2], dtype=torch.bool, device=self.device))
        metrics = {"loss": float(gaussian_nll(target, masked.mean, masked.var)),
                   "nll": float(gaussian_nll(target, out.mean, out.var)),
                   "rmse": float(torch.sqrt(((out.mean - target) ** 2).mean()))}
        context = 2 * self.cfg.window
        if obs.shape[0] > context:
            valid = torch.zeros(obs.shape[:2], dtype=torch.bool, device=self.device)
            valid[:context] = True
            ol = self.model(obs, action, valid)
            fut = slice(context - 1, None)  # step context-1 predicts o_context, the first unseen one
            metrics["nll_open_loop"] = float(gaussian_nll(target[fut], ol.mean[fut], ol.var[fut]))
            metrics["rmse_open_loop"] = float(torch.sqrt(((ol.mean[fut] - target[fut]) ** 2).mean()))
        return metrics

    @torch.no_grad()
    def predict(self, obs_context: torch.Tensor, actions_context: torch.Tensor,
                actions_future: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Open-loop N(o_C..o_{C+F-1}) in observation units, (F, B, D) mean and variance.

        obs_context (C, B, D); actions_context (C-1, B, A); actions_future (F, B, A).
        """
        c, f = obs_context.shape[0], actions_future.shape[0]
        if f < 1:
            raise ValueError("actions_future must hold at least one action")
        if c < 1 or actions_context.shape[0] != c - 1:
            raise ValueError(f"need C >= 1 context observations and C-1 context actions, got {c} and {actions_context.shape[0]}")
        self.model.eval()
        obs_ctx = self.model.normalise(obs_context.to(self.device, torch.float32))
        b, d = obs_ctx.shape[1:]
        obs = torch.cat([obs_ctx, obs_ctx.new_zeros(f - 1, b, d)], dim=0)  # unseen: zeros, masked
        action = torch.cat([actions_context, actions_future], dim=0).to(self.device, torch.float32)
        valid = torch.zeros(obs.shape[:2], dtype=torch.bool, device=self.device)
        valid[:c] = True
        out = self.model(obs, action, valid)
        return self.model.denormalise(out.mean[c - 1 :], out.var[c - 1 :])

    def state_dict(self) -> dict[str, Any]:
        return {"model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
                "mask_rng": self.mask_rng.get_state(), "config": asdict(self.cfg),
                "obs_dim": self.obs_dim, "action_dim": self.action_dim,
                "train_dt": self.train_dt, "steps": self.steps}

    @classmethod
    def from_state_dict(cls, state: dict[str, Any], device: str | torch.device = "cpu") -> Mts3Learner:
        """Rebuild a learner (config, normalisation, weights, optimiser) from :meth:`state_dict`."""
        fields = {k: tuple(v) if isinstance(v, list) else v for k, v in state["config"].items()}
        # checkpoints from before encoder_out_norm existed always had the encoders' LayerNorm
        fields.setdefault("encoder_out_norm", any(k.endswith("encoder.norm.weight") for k in state["model"]))
        d = state["obs_dim"]
        learner = cls(Mts3Config(**fields), d, state["action_dim"], torch.zeros(d), torch.ones(d), device)
        learner.load_state_dict(state)
        return learner

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if (state["obs_dim"], state["action_dim"]) != (self.obs_dim, self.action_dim):
            raise ValueError(f"checkpoint is for obs/action dims {state['obs_dim']}/{state['action_dim']}, "
                             f"this learner has {self.obs_dim}/{self.action_dim}")
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.mask_rng.set_state(state["mask_rng"])
        self.train_dt, self.steps = state["train_dt"], state["steps"]
