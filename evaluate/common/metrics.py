"""Errors in observation space per physical group, normalised, with bootstrap intervals over episodes."""

from __future__ import annotations

import numpy as np
from scipy import stats

from tawm_data.resampling.resample import STATIC_STD

GROUPS = {
    "hand": [0, 1, 2],
    "gripper": [3],
    "object_pos": [4, 5, 6, 11, 12, 13],
    "object_quat": [7, 8, 9, 10, 14, 15, 16, 17],
}
"""Meta-World's frame: hand xyz, gripper opening, then (pos, quat) of up to two objects."""

QUATERNIONS = ((7, 11), (14, 18))
"""The frame's two object orientations (slices): q and -q are the same rotation."""


def frame_scale(frames: np.ndarray) -> np.ndarray:
    """Per-dimension std on the training split; 0 marks a static (or zero-padded) dimension."""
    std = frames.astype(np.float64).std(axis=0)
    return np.where(std >= STATIC_STD, std, 0.0)


def group_dims(scale: np.ndarray) -> dict[str, np.ndarray]:
    """Each group's non-constant dimensions, and ``overall`` = all of them."""
    out = {g: np.array([d for d in dims if scale[d] > 0], dtype=int) for g, dims in GROUPS.items()}
    out = {g: d for g, d in out.items() if len(d)}
    out["overall"] = np.flatnonzero(scale > 0)
    return out


def nearer_sign(pred: np.ndarray, true: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``true`` with each object quaternion negated where -q lies nearer ``pred`` (docs/decisions.md)."""
    weight = np.where(scale > 0, 1.0 / np.where(scale > 0, scale, 1.0), 0.0)
    out = np.array(true, dtype=np.float64)
    for lo, hi in QUATERNIONS:
        p, t, w = pred[..., lo:hi], out[..., lo:hi], weight[lo:hi]
        flip = (((p + t) * w) ** 2).sum(-1) < (((p - t) * w) ** 2).sum(-1)
        out[..., lo:hi] = np.where(flip[..., None], -t, t)
    return out


def squared_errors(pred: np.ndarray, true: np.ndarray, scale: np.ndarray) -> dict[str, np.ndarray]:
    """Per group: mean over the group's dims of ((pred - true) / std)^2, shape pred.shape[:-1]."""
    safe = np.where(scale > 0, scale, 1.0)
    z = ((pred - true) / safe) ** 2
    return {g: z[..., dims].mean(axis=-1) for g, dims in group_dims(scale).items()}


MIN_CI_EPISODES = 5
"""Fewer test episodes than this: no interval (NaN); a bootstrap over 2-4 clusters means nothing."""


def rmse_with_ci(se: np.ndarray, episode: np.ndarray, n_boot: int = 500, seed: int = 0) -> tuple[float, float, float, int]:
    """RMSE of ``se`` (one per sample) and a 95 % bootstrap CI over whole episodes (NaN below the minimum).

    Returns (value, ci_low, ci_high, n_samples).
    """
    ids, inverse = np.unique(episode, return_inverse=True)
    sums = np.bincount(inverse, weights=se, minlength=len(ids))
    counts = np.bincount(inverse, minlength=len(ids)).astype(float)
    value = float(np.sqrt(sums.sum() / counts.sum()))
    if len(ids) < MIN_CI_EPISODES:
        return value, float("nan"), float("nan"), len(se)
    res = stats.bootstrap((sums, counts), lambda s, c: np.sqrt(s.sum() / c.sum()), paired=True,
                          vectorized=False, n_resamples=n_boot, method="percentile",
                          random_state=np.random.default_rng(seed))
    return value, float(res.confidence_interval.low), float(res.confidence_interval.high), len(se)
