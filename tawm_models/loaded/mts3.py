"""MTS3 checkpoints behind :class:`~tawm_models.loaded.base.LoadedModel`: a rollout predicts
observations (``latent`` False) after a context of 2·H observations at Δt_train; at
Δt = m·Δt_train a step is m applications with the action held (the paper's Appendix D)."""

from __future__ import annotations

from pathlib import Path

import torch

from tawm_models.loaded.base import LoadedModel, Prediction
from tawm_models.loaded.periods import Mode, Period, fixed_modes


class LoadedMts3(LoadedModel):
    """An :class:`~tawm_models.mts3.learner.Mts3Learner`: adjusted (round) is its only mode off Δt_train."""

    kind = "mts3"
    latent = False

    def __init__(self, learner, path: Path, info: dict, device: torch.device) -> None:
        super().__init__(path, info, float(learner.train_dt), device)
        self.learner, self.window = learner, learner.cfg.window

    def modes(self, dt: float | Period) -> list[Mode]:
        return fixed_modes(dt, self.train_dt, "round", direct=False)

    def context_steps(self, dt: float | Period) -> int:
        return 2 * self.window

    @torch.no_grad()
    def rollout(self, context: torch.Tensor, actions: torch.Tensor, dt: float | Period, mode: Mode,
                context_actions: torch.Tensor | None = None) -> Prediction:
        """Mean observations: the start's, then after each step (the m-th of its applications)."""
        m, between = mode.applications, actions[:0] if context_actions is None else context_actions
        mean, _ = self.learner.predict(context, between, actions.repeat_interleave(m, dim=0))
        return Prediction(torch.cat([context[-1:].to(mean), mean[m - 1 :: m]]))
