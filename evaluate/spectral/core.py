"""Spectral estimators on plain arrays (no store): the numerics behind ``evaluate.spectral``.

Signals are sampled every ``h`` seconds, time along axis 0. The PSD is Welch's (Hann, 50 % overlap),
one-sided, units²/Hz; C(f) is the fraction of non-DC power in 0 < f' <= f, piecewise linear, so
f_max(q) and the aliased fraction 1 - q are read off one curve.
"""

from __future__ import annotations

import numpy as np
from scipy import signal


def welch_psd(x: np.ndarray, h: float, nperseg: int) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD of ``x`` (T, D) sampled every ``h`` s: frequencies (F,) and PSD (F, D)."""
    nperseg = min(nperseg, x.shape[0])
    freqs, psd = signal.welch(x, fs=1.0 / h, window="hann", nperseg=nperseg, noverlap=nperseg // 2,
                              detrend="constant", scaling="density", axis=0)
    return freqs, psd


def velocity(x: np.ndarray, h: float) -> np.ndarray:
    """Forward finite-difference velocity (T-1, D): the change a model must predict, per second."""
    return np.diff(x, axis=0) / h


def cumulative_power(psd: np.ndarray) -> np.ndarray:
    """C at every bin (F, ...), C[0] = 0 at DC and C[-1] = 1; all-zero columns stay 0."""
    c = np.cumsum(psd[1:], axis=0)
    total = c[-1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.where(total > 0, c / np.where(total > 0, total, 1.0), 0.0)
    return np.concatenate([np.zeros_like(c[:1]), c], axis=0)


def fmax_from_cumulative(freqs: np.ndarray, cum: np.ndarray, fraction: float) -> np.ndarray:
    """Smallest f with C(f) >= ``fraction`` per trailing column of ``cum`` (NaN without power)."""
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must be in (0, 1), got {fraction}")
    reached = cum >= fraction
    i = np.argmax(reached, axis=0)  # first bin at or above the fraction; >= 1 since C[0] = 0
    has_power = reached.any(axis=0)
    i = np.clip(i, 1, len(freqs) - 1)
    c_hi = np.take_along_axis(cum, i[None], axis=0)[0]
    c_lo = np.take_along_axis(cum, (i - 1)[None], axis=0)[0]
    f_hi, f_lo = freqs[i], freqs[i - 1]
    # Linear interpolation inside the bin where C crosses the fraction (C is piecewise linear).
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(c_hi > c_lo, (fraction - c_lo) / (c_hi - c_lo), 1.0)
    out = f_lo + w * (f_hi - f_lo)
    return np.where(has_power, out, np.nan)


def fraction_above(freqs: np.ndarray, cum: np.ndarray, f: float) -> np.ndarray:
    """Fraction of non-DC power above ``f`` (the power a sampling at Nyquist f folds back)."""
    if f >= freqs[-1]:
        return np.where(cum[-1] > 0, 0.0, np.nan)
    below = np.array([np.interp(f, freqs, cum[:, j]) for j in range(cum.shape[1])])
    return np.where(cum[-1] > 0, 1.0 - below, np.nan)


def reconstruct_linear(samples: np.ndarray, k: int) -> np.ndarray:
    """Rows every k-th instant → every instant of the sampled span, by straight lines."""
    n = (samples.shape[0] - 1) * k + 1
    if samples.shape[0] == 1:
        return samples.copy()
    t = np.arange(n)
    i = np.minimum(t // k, samples.shape[0] - 2)  # the last instant sits at the end of the last segment
    w = ((t - i * k) / k)[:, None]
    return samples[i] * (1.0 - w) + samples[i + 1] * w


def reconstruct_bandlimited(samples: np.ndarray, k: int) -> np.ndarray:
    """Rows every k-th instant → every instant of the sampled span, by windowed-sinc interpolation.

    ``resample_poly`` (an episode is not periodic), with the end-to-end line taken out and added back
    and a Kaiser window, beta = 10 (docs/decisions.md).
    """
    n = (samples.shape[0] - 1) * k + 1
    if k == 1:
        return samples.copy()
    ramp_s = np.linspace(samples[0], samples[-1], samples.shape[0])
    ramp = np.linspace(samples[0], samples[-1], n)
    up = signal.resample_poly(samples - ramp_s, k, 1, axis=0, padtype="line", window=("kaiser", 10.0))
    return up[:n] + ramp


def reconstruction_sse(x: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Squared error per column of the linear and band-limited rebuilds over the sampled span only.

    Returns (sse_linear, sse_band, n_rows).
    """
    samples = x[::k]
    if samples.shape[0] < 2:
        return np.full(x.shape[1], np.nan), np.full(x.shape[1], np.nan), 0
    truth = x[: (samples.shape[0] - 1) * k + 1]
    lin = reconstruct_linear(samples, k)
    band = reconstruct_bandlimited(samples, k)
    return ((lin - truth) ** 2).sum(0), ((band - truth) ** 2).sum(0), truth.shape[0]


def bootstrap_weights(n_items: int, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """(n_boot, n_items) resampling weights (counts / n_items) for a mean over resampled items."""
    idx = rng.integers(0, n_items, size=(n_boot, n_items))
    counts = np.stack([np.bincount(row, minlength=n_items) for row in idx])
    return counts / n_items
