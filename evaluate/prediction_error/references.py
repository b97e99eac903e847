"""Predictors scored by ``evaluate.prediction_error``: the reference floors and a common protocol.

Each rolls out open loop at Δt = k·h with the recorded actions and returns its frames, step 0 included.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from evaluate.common.metrics import nearer_sign
from tawm_data.common.observation import FRAME, FRAME_DIM, GOAL, PREVIOUS_FRAME
from tawm_data.resampling.resample import Dataset
from tawm_models.loaded.periods import Period


@dataclass
class Rollout:
    """An open-loop prediction of ``horizon`` steps for B sequences."""

    frames: np.ndarray  # (H+1, B, 18)
    reward: np.ndarray | None = None  # (H, B) predicted reward of each step
    latent_error: np.ndarray | None = None  # (H, B) ||z_pred - h(s_true)||^2 per latent dim
    readout_truth: np.ndarray | None = None  # (H+1, B, 18) readout of the encoded true observations
    latent_hold_error: np.ndarray | None = None  # (H, B) as latent_error for z = h(s_0)
    latent_cv_error: np.ndarray | None = None  # (H, B) as latent_error for z_0 + m·(z_0 - z_-1)


class Predictor(Protocol):
    name: str
    kind: str  # "reference", or the model's kind (a label)

    def fit(self, ds: Dataset, train: np.ndarray, ks: list[int]) -> None: ...

    def rollout(self, ds: Dataset, start: np.ndarray, period: Period, horizon: int) -> Rollout: ...


def sequence_rows(start: np.ndarray, k: int, horizon: int) -> np.ndarray:
    """(H+1, B) rows of each sequence's observations."""
    return start[None, :] + k * np.arange(horizon + 1)[:, None]


class Hold:
    """The next frame is the current frame."""

    name, kind = "hold", "reference"

    def fit(self, ds: Dataset, train: np.ndarray, ks: list[int]) -> None:
        pass

    def rollout(self, ds: Dataset, start: np.ndarray, period: Period, horizon: int) -> Rollout:
        return Rollout(np.repeat(ds.frame[start][None], horizon + 1, axis=0).astype(np.float64))


class ConstantVelocity:
    """Extrapolate the change since the previous frame at constant rate (quaternions sign-aligned)."""

    name, kind = "constant-velocity", "reference"

    def fit(self, ds: Dataset, train: np.ndarray, ks: list[int]) -> None:
        pass

    def rollout(self, ds: Dataset, start: np.ndarray, period: Period, horizon: int) -> Rollout:
        obs = ds.obs_at(start, np.full_like(start, period.k)).astype(np.float64)
        now = obs[:, FRAME]
        prev = nearer_sign(now, obs[:, PREVIOUS_FRAME], np.ones(FRAME_DIM))
        steps = np.arange(horizon + 1)[:, None, None]
        return Rollout(now[None] + steps * (now - prev)[None])


class Linear:
    """Per-Δt least squares frame' - frame = W [obs, action, 1], fit on the training split, rolled out."""

    name, kind = "linear", "reference"

    def __init__(self, ridge: float = 1e-6) -> None:
        self.ridge = ridge
        self.weights: dict[int, np.ndarray] = {}

    def fit(self, ds: Dataset, train: np.ndarray, ks: list[int]) -> None:
        for k in ks:
            start = np.flatnonzero(ds.sequence_mask(k, 1, train))
            if len(start) == 0:
                continue
            x = self._features(ds.obs_at(start, np.full_like(start, k)), ds.action[start])
            y = ds.frame[start + k].astype(np.float64) - ds.frame[start]
            gram = x.T @ x + self.ridge * len(x) * np.eye(x.shape[1])
            self.weights[k] = np.linalg.solve(gram, x.T @ y)

    @staticmethod
    def _features(obs: np.ndarray, action: np.ndarray) -> np.ndarray:
        return np.concatenate([obs, action, np.ones((len(obs), 1))], axis=1).astype(np.float64)

    def rollout(self, ds: Dataset, start: np.ndarray, period: Period, horizon: int) -> Rollout:
        k = period.k
        if k not in self.weights:
            raise KeyError(f"linear predictor has no fit at k = {k}")
        rows = sequence_rows(start, k, horizon)
        obs = ds.obs_at(start, np.full_like(start, k)).astype(np.float64)
        now, prev, goal = obs[:, FRAME], obs[:, PREVIOUS_FRAME], obs[:, GOAL]
        out = [now]
        for m in range(horizon):
            x = self._features(np.concatenate([now, prev, goal], axis=1), ds.action[rows[m]])
            now, prev = now + x @ self.weights[k], now
            out.append(now)
        return Rollout(np.stack(out))


REFERENCES = {"hold": Hold, "constant-velocity": ConstantVelocity, "linear": Linear}
