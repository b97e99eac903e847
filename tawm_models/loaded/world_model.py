"""TD-MPC2-style checkpoints (time-aware or fixed-Δt) behind :class:`~tawm_models.loaded.base.LoadedModel`."""

from __future__ import annotations

from pathlib import Path

import torch

from tawm_models.loaded.base import LoadedModel
from tawm_models.loaded.periods import Mode, Period, check_rule, fixed_modes, seconds_of


class LoadedWorldModel(LoadedModel):
    """A :class:`~tawm_models.world_model.WorldModel`; a fixed one's adjusted mode counts its
    applications by ``adjust`` (round or ceil)."""

    def __init__(self, model, path: Path, info: dict, device: torch.device, adjust: str = "round") -> None:
        super().__init__(path, info, model.train_dt, device)
        self.model, self.adjust, self.kind = model, check_rule(adjust), model.kind

    def modes(self, dt: float | Period) -> list[Mode]:
        return super().modes(dt) if self.train_dt is None else fixed_modes(dt, self.train_dt, self.adjust)

    @torch.no_grad()
    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        return self.model.encode(obs)

    @torch.no_grad()
    def step(self, z: torch.Tensor, a: torch.Tensor, dt: float | Period,
             mode: Mode) -> tuple[torch.Tensor, torch.Tensor]:
        """``mode.applications`` of the dynamics; the reward is the last application's."""
        dt_in = None if self.train_dt is not None else torch.full((len(z),), seconds_of(dt), device=z.device)
        for _ in range(mode.applications):
            z_prev, z = z, self.model.dynamics(z, a, dt_in)
        return z, self.model.predict_reward(z_prev, a, dt_in, z)
