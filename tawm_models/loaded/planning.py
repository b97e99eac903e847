"""Planning models (``tawm_models.planner.PlanningModel``) by the closed loop's controller mode,
whatever the kind: time-aware, direct, adjusted (a TD-MPC2 checkpoint), mts3 or mts3-authors
(an MTS3 checkpoint beside ``value_checkpoint``'s reward, value and policy)."""

from __future__ import annotations

from dataclasses import dataclass

HISTORY_MODES = ("mts3", "mts3-authors")
"""Modes whose planning model keeps a history per environment: one per cell, told each action."""


@dataclass(frozen=True)
class Pairing:
    """A headless checkpoint beside another's heads: mode, rule, warm-up steps, policy
    trajectories or not, whether the heads must be fixed-Δt."""

    mode: str
    rule: str = "round"
    warmup: int = 0
    policy_trajectories: bool = True
    fixed_heads: bool = False


def pairing(protocol: str, window: int) -> Pairing:
    """MTS3 of window H by ``protocol``: adapter (docs/mts3.md) or authors."""
    if protocol == "authors":
        return Pairing("mts3-authors", "ceil", 2 * window, policy_trajectories=False, fixed_heads=True)
    return Pairing("mts3")


def keeps_history(mode: str) -> bool:
    return mode in HISTORY_MODES


def load_planner(checkpoint: str, device: str, mode: str, adjust: str = "round", value_checkpoint: str = "",
                 n_envs: int = 1):
    """The planning model of ``checkpoint`` in ``mode`` (``adjust``: the adjusted mode's rule)."""
    if mode == "mts3":
        from tawm_models.mts3.planning import load_mts3_planning

        return load_mts3_planning(checkpoint, value_checkpoint, n_envs, device)[0]
    if mode == "mts3-authors":
        from tawm_models.mts3.planning_authors import load_mts3_authors_planning

        return load_mts3_authors_planning(checkpoint, value_checkpoint, n_envs, device)[0]
    from tawm_models.planner_models import FIXED_MODES, load_planning_model

    return load_planning_model(checkpoint, device, mode if mode in FIXED_MODES else None, adjust)[0]
