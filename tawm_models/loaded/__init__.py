"""One model interface for every evaluation: :func:`load` a checkpoint of any kind as a
:class:`LoadedModel`; Δt travels as a :class:`Period`; the direct/adjusted rule and the
whole-multiple test are written once (:mod:`.periods`)."""

from __future__ import annotations

from pathlib import Path

from tawm_models.loaded.base import LoadedModel, Prediction, Split
from tawm_models.loaded.periods import (
    Mode,
    Period,
    adjusted_steps,
    divides,
    fixed_modes,
    whole_multiple,
)

__all__ = ["LoadedModel", "Mode", "Period", "Prediction", "Split", "adjusted_steps", "divides", "fixed_modes", "load",
           "whole_multiple"]


def load(path: str | Path, device: str = "auto", adjust: str = "round") -> LoadedModel:
    """The checkpoint (file or run folder) at ``path`` behind the interface of its kind;
    ``adjust``: a fixed-Δt model's adjusted-mode rule (round or ceil)."""
    from tawm_models.checkpoint import load_checkpoint, metadata, world_model_of
    from tawm_models.device import resolve_device

    dev = resolve_device(device)
    ckpt = load_checkpoint(path, map_location=dev)
    if ckpt.get("kind") == "mts3":
        from tawm_models.loaded.mts3 import LoadedMts3
        from tawm_models.mts3.learner import Mts3Learner

        return LoadedMts3(Mts3Learner.from_state_dict(ckpt["learner"], dev), Path(path), metadata(ckpt), dev)
    from tawm_models.loaded.world_model import LoadedWorldModel

    return LoadedWorldModel(world_model_of(ckpt, path, dev), Path(path), metadata(ckpt), dev, adjust)
