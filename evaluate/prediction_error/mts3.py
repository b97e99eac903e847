"""MTS3 checkpoints as predictors for ``evaluate.prediction_error`` (the Appendix D protocol).

After a context of 2·H observations at its training Δt it predicts open loop; a Δt-step of
m·Δt_train is m applications with the action held (round(Δt/Δt_train), noted, when inexact).
Only frame errors are scored, at starts whose whole context is exact data (:meth:`context_mask`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from evaluate.prediction_error.references import Rollout, sequence_rows
from tawm_data.common.errors import UserError
from tawm_data.resampling.resample import FRAME_DIM, Dataset


def applications(k: int, h: float, train_dt: float) -> tuple[int, bool]:
    """(MTS3 applications per Δt-step of k·h, whether that is exact: Δt = m·Δt_train)."""
    ratio = k * h / train_dt
    m = max(1, round(ratio))
    return m, abs(ratio - m) < 1e-9 * max(ratio, 1.0)


class Mts3Predictor:
    """Open-loop MTS3 predictions after a 2·H context, scored on their decoded frames."""

    kind = "mts3"

    def __init__(self, path: Path, ckpt: dict, device: torch.device, batch: int = 256) -> None:
        from tawm_models.mts3.learner import Mts3Learner

        self.learner = Mts3Learner.from_state_dict(ckpt["learner"], device)
        self.name = path.parent.parent.name if path.suffix == ".pt" else path.name
        self.test_episodes = ckpt["dataset"]["split"]["test"]
        self.val_episodes = ckpt["dataset"]["split"].get("val", [])
        self.train_dt = float(self.learner.train_dt)
        self.context = 2 * self.learner.cfg.window
        self.mode, self.batch, self._h = "", batch, None
        self._masks: dict[tuple[int, int], np.ndarray] = {}

    def _k_train(self, ds: Dataset) -> int:
        try:
            return ds.k_of(self.train_dt)
        except UserError:
            raise UserError(f"{self.name} was trained at Δt = {self.train_dt * 1e3:g} ms, not a multiple of this "
                            f"store's h = {ds.physics_dt * 1e3:g} ms: evaluate it on its own store") from None

    def modes(self, k: int) -> list[tuple[str, str]]:
        note = f"train_dt_ms={self.train_dt * 1e3:g}; context {self.context} steps"
        m, exact = applications(k, self._h, self.train_dt)
        if m == 1 and exact:
            return [("", note)]
        flag = "" if exact else f"; Δt/Δt_train = {k * self._h / self.train_dt:.3g} not a whole number"
        return [("adjusted", f"{note}; applied {m}x{flag}")]

    def fit(self, ds: Dataset, train: np.ndarray, ks: list[int]) -> None:
        """Nothing to fit: the normalisation came from the training split and is in the checkpoint."""
        self._h = ds.physics_dt
        self._k_train(ds)

    def context_mask(self, ds: Dataset, k: int, horizon: int) -> np.ndarray:
        """Rows that can start a scored sequence: the 2·H - 1 Δt_train-steps before them are exact."""
        key = (id(ds), len(ds.rem))
        if key not in self._masks:
            kt, steps = self._k_train(ds), self.context - 1
            ok = ds.sequence_mask(kt, steps)
            mask, shift = np.zeros_like(ok), steps * kt
            if shift < len(ok):
                mask[shift:] = ok[: len(ok) - shift]  # a chain of exact steps never leaves its episode
            self._masks[key] = mask
        return self._masks[key]

    @torch.no_grad()
    def rollout(self, ds: Dataset, start: np.ndarray, k: int, horizon: int) -> Rollout:
        kt = self._k_train(ds)
        if not self.context_mask(ds, k, horizon)[start].all():
            raise ValueError("some starts lack MTS3's exact context: sample them from context_mask")
        m, _ = applications(k, ds.physics_dt, self.train_dt)
        ctx_rows = start[None, :] + kt * np.arange(1 - self.context, 1)[:, None]  # (C, B), last = start
        rows = sequence_rows(start, k, horizon)
        frames = [ds.frame[start].astype(np.float64)]
        preds = []
        for lo in range(0, len(start), self.batch):
            sl = slice(lo, lo + self.batch)
            obs = torch.from_numpy(ds.obs_at(ctx_rows[:, sl], kt).astype(np.float32))
            act_ctx = torch.from_numpy(ds.action[ctx_rows[:-1, sl]])
            future = np.repeat(rows[:-1, sl], m, axis=0)  # each Δt-step's action, held m times
            mean, _ = self.learner.predict(obs, act_ctx, torch.from_numpy(ds.action[future]))
            preds.append(mean[m - 1 :: m, :, :FRAME_DIM].double().cpu().numpy())  # after each m-th
        pred = np.concatenate(preds, axis=1)
        return Rollout(np.concatenate([np.stack(frames), pred], axis=0))

