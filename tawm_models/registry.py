"""Learner kinds the trainer can train, by name, and the protocol they follow.

``LEARNERS`` maps ``--model`` names to ``"module:Class"``; a new model (e.g. MTS3) joins by
adding one entry. The class provides::

    @classmethod
    def from_train_config(cls, kind: str, cfg: TrainConfig, obs_dim: int, action_dim: int,
                          device: torch.device) -> Learner

and the :class:`Learner` protocol below. The trainer asks the learner for its ``horizon`` (the
sequence length H of its batches) and whether it is ``time_aware``: a time-aware learner gets
the ``--dt`` mixture, any other one sequences at the single Δt ``--dt.fixed``.

Two optional methods: ``fit_to_data(ds, split)``, called once right after construction with the
trainer's Dataset and episode split (MTS3: checks its long sequences exist and takes its
observation normalisation from the training split), and ``model_info() -> dict``, which
replaces the TD-MPC2 ``arch`` entry of the checkpoint's ``model`` metadata.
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
    """Steps H of the sequences ``update`` and ``evaluate`` take (obs has H+1)."""
    time_aware: bool
    """Whether batches may mix Δt (True) or must all be at ``--dt.fixed``."""

    def update(self, batch) -> dict[str, float]:
        """Train on one Batch; the loss components as floats (logged to metrics.csv)."""

    def evaluate(self, batch) -> dict[str, float]:
        """The same losses on a Batch without training (validation)."""

    def state_dict(self) -> dict:
        """Everything needed to continue training bit-identically (weights, optimisers, ...)."""

    def load_state_dict(self, state: dict) -> None: ...


def learner_class(kind: str) -> type:
    """The class registered for ``kind``, imported on demand."""
    if kind not in LEARNERS:
        raise UserError(f"unknown --model {kind!r}: use one of {', '.join(sorted(LEARNERS))}")
    module, _, name = LEARNERS[kind].partition(":")
    return getattr(importlib.import_module(module), name)
