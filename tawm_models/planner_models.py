"""TD-MPC2 world models as planning models (``tawm_models.planner.PlanningModel``).

Time-aware models condition every component on the planning step; a fixed-Δt model applies D once
per step (``direct``) or n times (``adjusted``, the paper's purple curves; n by :data:`ADJUST_RULES`).
"""

from __future__ import annotations

from pathlib import Path

import torch

from tawm_data.common.errors import UserError
from tawm_data.common.units import format_ms
from tawm_models.loaded.periods import ADJUST_RULES, adjusted_steps, check_rule, divides
from tawm_models.world_model import WorldModel

FIXED_MODES = ("direct", "adjusted")
__all__ = ["ADJUST_RULES", "FIXED_MODES", "WorldModelPlanning", "adjusted_steps", "divides", "load_planning_model"]


class WorldModelPlanning:
    """A :class:`~tawm_models.world_model.WorldModel` seen through the planner's protocol."""

    def __init__(self, model: WorldModel, mode: str = "time-aware", discount: float = 0.95,
                 adjust: str = "round", discount_per: str = "step", dt_ref: float = 0.025) -> None:
        if model.time_aware and mode != "time-aware":
            raise UserError(f"a time-aware model plans in mode 'time-aware', not {mode!r}")
        if not model.time_aware and mode not in FIXED_MODES:
            raise UserError(f"a fixed-Δt model plans in mode {' or '.join(FIXED_MODES)}, not {mode!r}")
        self.model, self.mode, self.discount, self.adjust = model, mode, float(discount), check_rule(adjust)
        self.discount_per, self.dt_ref = discount_per, float(dt_ref)
        self.action_dim = model.action_dim
        self.time_aware = model.time_aware

    def _dt(self, dt: float) -> float | None:
        return dt if self.time_aware else None  # a fixed model takes no Δt input

    def discount_at(self, dt: float) -> float:
        """Discount of one planning step of ``dt``: as the value was trained (--learner.discount-per)."""
        return self.discount ** (dt / self.dt_ref) if self.discount_per == "second" else self.discount

    def steps(self, dt: float) -> int:
        """Model applications per planning step of ``dt``."""
        return adjusted_steps(dt, self.model.train_dt, self.adjust) if self.mode == "adjusted" else 1

    def note(self, dt: float) -> str:
        """What a table should say about this model at ``dt`` (empty when nothing)."""
        if self.time_aware:
            return ""
        train = self.model.train_dt
        if self.mode == "adjusted" and not divides(dt, train):
            return f"{format_ms(dt)} is not a multiple of train Δt {format_ms(train)}: {self.steps(dt)} applications"
        return ""

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        return self.model.encode(obs)

    def dynamics(self, z: torch.Tensor, a: torch.Tensor, dt: float) -> torch.Tensor:
        for _ in range(self.steps(dt)):
            z = self.model.dynamics(z, a, self._dt(dt))
        return z

    def reward(self, z: torch.Tensor, a: torch.Tensor, dt: float, next_z: torch.Tensor | None = None) -> torch.Tensor:
        if next_z is None and self.model.cfg.reward_input == "next-latent":
            next_z = self.dynamics(z, a, dt)  # every application of the adjusted mode
        return self.model.predict_reward(z, a, self._dt(dt), next_z)

    def value(self, z: torch.Tensor, a: torch.Tensor, dt: float) -> torch.Tensor:
        return self.model.Q(z, a, self._dt(dt), "avg")

    def value_heads(self, z: torch.Tensor, a: torch.Tensor, dt: float) -> torch.Tensor:
        """Every Q head's value, (num_q, ..., 1)."""
        return self.model.two_hot.decode(self.model.Q(z, a, self._dt(dt), "all"))

    def policy(self, z: torch.Tensor, dt: float, generator: torch.Generator | None) -> tuple[torch.Tensor, torch.Tensor]:
        action, info = self.model.pi(z, self._dt(dt), generator=generator)
        return action, info["mu"]


def load_planning_model(path: str | Path, device: str = "auto", mode: str | None = None,
                        adjust: str = "round") -> tuple[WorldModelPlanning, dict]:
    """A checkpoint's model as a planning model, and the checkpoint's metadata."""
    from tawm_models.checkpoint import load_world_model

    model, info = load_world_model(path, device)
    learner = info.get("config", {}).get("learner", {})
    chosen = "time-aware" if model.time_aware else (mode or "direct")
    return WorldModelPlanning(model, chosen, float(learner.get("discount", 0.95)), adjust,
                              learner.get("discount_per", "step"), float(learner.get("dt_ref", 0.025))), info
