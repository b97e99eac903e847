"""What every loaded checkpoint offers an evaluation (:class:`LoadedModel`), whatever its kind."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from tawm_models.loaded.periods import Mode, Period

if TYPE_CHECKING:
    import torch


@dataclass(frozen=True)
class Split:
    """The episodes a checkpoint was trained, validated and tested on."""

    train: tuple[int, ...]
    val: tuple[int, ...]
    test: tuple[int, ...]

    @classmethod
    def of(cls, split: dict) -> Split:
        return cls(*(tuple(int(e) for e in split.get(part, ())) for part in ("train", "val", "test")))


class LoadedModel:
    """A checkpoint of any kind, as evaluations use it.

    ``kind`` (printable), ``train_dt`` (None for time-aware), ``split``, ``info`` (the
    checkpoint without weights); ``modes(dt)`` at a Δt, ``encode(obs)``, ``step(z, a, dt, mode)``.
    Optional: ``context_steps(dt)`` past observations needed before a rollout; ``latent``
    False for a model that predicts observations itself (``predict``) rather than latents."""

    kind: str
    train_dt: float | None
    latent = True

    def __init__(self, path: Path, info: dict, train_dt: float | None, device: torch.device) -> None:
        self.path, self.info, self.train_dt, self.device = Path(path), info, train_dt, device
        self.split = Split.of(info["dataset"]["split"])

    def modes(self, dt: float | Period) -> list[Mode]:
        return [Mode()]

    def context_steps(self, dt: float | Period) -> int:
        """Observations at Δt_train, the start the last, needed before a rollout (0: none)."""
        return 0

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError(f"a {self.kind} model has no encoder")

    def step(self, z: torch.Tensor, a: torch.Tensor, dt: float | Period,
             mode: Mode) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The latent after one step of ``dt`` holding ``a`` in ``mode``, and the step's reward."""
        raise NotImplementedError(f"a {self.kind} model does not step latents")
