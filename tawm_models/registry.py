"""Learner kinds the trainer can train, by name (``--model``), and the protocol they follow.

A learner class has ``from_train_config(kind, cfg, obs_dim, action_dim, device)`` and the
:class:`Learner` methods; optional ``fit_to_data(ds, split)`` and ``model_info() -> dict``.
"""

from __future__ import annotations

import importlib
from typing import Protocol

from tawm_data.common.errors import UserError

LEARNERS: dict[str, str] = {
    "tawm": "tawm_models.agent:TDMPC2Learner",
    "fixed": "tawm_models.agent:TDMPC2Learner",
    "mts3": "tawm_models.mts3.learner:Mts3Learner",
}


class Learner(Protocol):
    horizon: int
    """Steps H of the training sequences (obs has H+1)."""
    time_aware: bool
    """Whether batches may mix Δt (True) or must all be at ``--dt.fixed``."""

    def update(self, batch) -> dict[str, float]:
        """Train on one Batch; the loss components as floats."""

    def evaluate(self, batch) -> dict[str, float]:
        """The same losses on a Batch without training (validation)."""

    def state_dict(self) -> dict:
        """Everything needed to continue training bit-identically."""

    def load_state_dict(self, state: dict) -> None: ...


def learner_class(kind: str) -> type:
    """The class registered for ``kind``, imported on demand."""
    if kind not in LEARNERS:
        raise UserError(f"unknown --model {kind!r}: use one of {', '.join(sorted(LEARNERS))}")
    module, _, name = LEARNERS[kind].partition(":")
    return getattr(importlib.import_module(module), name)
