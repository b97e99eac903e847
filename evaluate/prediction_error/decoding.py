"""Models whose rollouts predict observations (``LoadedModel.latent`` False) as predictors for
``evaluate.prediction_error`` (the Appendix D protocol).

After the context the model asks for (``context_steps`` observations at its training Δt) it
predicts open loop in its mode at Δt. Only frame errors are scored, at starts whose whole
context is exact data (:meth:`DecodingPredictor.context_mask`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from evaluate.prediction_error.model_base import ModelPredictor
from evaluate.prediction_error.references import Rollout, sequence_rows
from tawm_data.common.errors import UserError
from tawm_data.common.observation import FRAME
from tawm_data.resampling.resample import Dataset
from tawm_models.loaded import LoadedModel, Period


class DecodingPredictor(ModelPredictor):
    """Open-loop predictions of observations after the model's context, scored on their frames."""

    def __init__(self, path: Path, model: LoadedModel, batch: int = 256) -> None:
        super().__init__(path, model)
        self.batch = batch
        self._masks: dict[tuple[int, int], np.ndarray] = {}

    def _k_train(self, ds: Dataset) -> int:
        try:
            return ds.k_of(self.train_dt)
        except UserError:
            raise UserError(f"{self.name} was trained at Δt = {self.train_dt * 1e3:g} ms, not a multiple of this "
                            f"store's h = {ds.physics_dt * 1e3:g} ms: evaluate it on its own store") from None

    def fit(self, ds: Dataset, train: np.ndarray, ks: list[int]) -> None:
        """Nothing to fit: the normalisation came from the training split and is in the checkpoint."""
        self._k_train(ds)

    def context_mask(self, ds: Dataset, period: Period, horizon: int) -> np.ndarray:
        """Rows that can start a scored sequence: the context's Δt_train-steps before them are exact."""
        key = (id(ds), len(ds.rem))
        if key not in self._masks:
            kt, steps = self._k_train(ds), self.model.context_steps(period) - 1
            ok = ds.sequence_mask(kt, steps)
            mask, shift = np.zeros_like(ok), steps * kt
            if shift < len(ok):
                mask[shift:] = ok[: len(ok) - shift]  # a chain of exact steps never leaves its episode
            self._masks[key] = mask
        return self._masks[key]

    @torch.no_grad()
    def rollout(self, ds: Dataset, start: np.ndarray, period: Period, horizon: int) -> Rollout:
        kt, context = self._k_train(ds), self.model.context_steps(period)
        if not self.context_mask(ds, period, horizon)[start].all():
            raise ValueError("some starts lack the model's exact context: sample them from context_mask")
        ctx_rows = start[None, :] + kt * np.arange(1 - context, 1)[:, None]  # (C, B), last = start
        rows = sequence_rows(start, period.k, horizon)
        preds = []
        for lo in range(0, len(start), self.batch):
            sl = slice(lo, lo + self.batch)
            obs = torch.from_numpy(ds.obs_at(ctx_rows[:, sl], kt).astype(np.float32))
            act_ctx = torch.from_numpy(ds.action[ctx_rows[:-1, sl]])
            states = self.model.rollout(obs, torch.from_numpy(ds.action[rows[:-1, sl]]), period, self.mode,
                                        act_ctx).states
            preds.append(states[1:, ..., FRAME].double().cpu().numpy())
        pred = np.concatenate(preds, axis=1)
        return Rollout(np.concatenate([ds.frame[start].astype(np.float64)[None], pred], axis=0))
