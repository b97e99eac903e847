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


@dataclass(frozen=True)
class Prediction:
    """``states`` (F+1, B, ·), the start's first, and rewards (F, B) if any."""

    states: torch.Tensor
    reward: torch.Tensor | None = None


class LoadedModel:
    """A checkpoint of any kind, as evaluations use it.

    ``kind`` (printable), ``train_dt`` (None for time-aware), ``split``, ``info`` (the
    checkpoint without weights); ``modes(dt)``, ``context_steps(dt)`` and ``rollout`` for every
    kind; ``encode(obs)`` and ``step(z, a, dt, mode)`` where ``latent``: its states are latents
    (read out by the evaluation), else observations."""

    kind: str
    train_dt: float | None
    latent = True

    def __init__(self, path: Path, info: dict, train_dt: float | None, device: torch.device) -> None:
        self.path, self.info, self.train_dt, self.device = Path(path), info, train_dt, device
        self.split = Split.of(info["dataset"]["split"])

    def modes(self, dt: float | Period) -> list[Mode]:
        return [Mode()]

    def context_steps(self, dt: float | Period) -> int:
        """Observations a rollout reads, the start the last, Δt_train apart (1: the start alone)."""
        return 1

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError(f"a {self.kind} model has no encoder: use rollout")

    def step(self, z: torch.Tensor, a: torch.Tensor, dt: float | Period,
             mode: Mode) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The latent after one step of ``dt`` holding ``a`` in ``mode``, and the step's reward."""
        raise NotImplementedError(f"a {self.kind} model does not step latents: use rollout")

    def rollout(self, context: torch.Tensor, actions: torch.Tensor, dt: float | Period, mode: Mode,
                context_actions: torch.Tensor | None = None) -> Prediction:
        """Open loop from ``context`` (C, B, D; C-1 ``context_actions``), each of ``actions``
        (F, B, A) held for ``dt``: here encode, then step."""
        import torch

        z = self.encode(context[-1])
        states, rewards = [z], []
        for a in actions:
            z, r = self.step(z, a, dt, mode)
            states.append(z)
            rewards.append(None if r is None else r.reshape(len(z)))
        known = rewards and all(r is not None for r in rewards)
        return Prediction(torch.stack(states), torch.stack(rewards) if known else None)
