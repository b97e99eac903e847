"""MTS3 checkpoints behind :class:`~tawm_models.loaded.base.LoadedModel`: they predict
observations themselves (``latent`` False) after a context of 2·H observations at Δt_train;
at Δt = m·Δt_train a step is m applications with the action held (the paper's Appendix D)."""

from __future__ import annotations

from pathlib import Path

import torch

from tawm_models.loaded.base import LoadedModel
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
    def predict(self, obs_context: torch.Tensor, actions_context: torch.Tensor, actions: torch.Tensor,
                mode: Mode) -> torch.Tensor:
        """Mean observations after each step, (F, B, D), from a context (C, B, D) and (C-1, B, A)
        and one action per step (F, B, A), each held for ``mode.applications``."""
        m = mode.applications
        mean, _ = self.learner.predict(obs_context, actions_context, actions.repeat_interleave(m, dim=0))
        return mean[m - 1 :: m]
