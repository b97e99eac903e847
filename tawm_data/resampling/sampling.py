"""Δt mixtures as the paper trains (§4.2, Appendix B), and the batch sampler over a Dataset."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tawm_data.common.errors import UserError
from tawm_data.common.units import format_ms
from tawm_data.resampling.resample import Batch, Dataset


@dataclass(frozen=True)
class DtSampler:
    """A distribution of Δt (seconds): ``loguniform``/``uniform`` on [low, high], or ``choice``.

    Continuous draws are snapped to the nearest (in log Δt) multiple of h that has exact data for
    the sequences asked for; a ``choice`` or ``fixed`` value without data is refused instead.
    ``per`` is ``sample`` (a Δt per training sample), ``episode`` (one drawn per episode, as the
    paper's Algorithm 1) or ``period`` (each episode's own recorded control period).
    """

    kind: str
    low: float = 0.0
    high: float = 0.0
    values: tuple[float, ...] = field(default_factory=tuple)
    per: str = "sample"

    @classmethod
    def loguniform(cls, low: float, high: float, per: str = "sample") -> DtSampler:
        return cls("loguniform", low, high, per=per)

    @classmethod
    def uniform(cls, low: float, high: float, per: str = "sample") -> DtSampler:
        return cls("uniform", low, high, per=per)

    @classmethod
    def choice(cls, values: list[float], per: str = "sample") -> DtSampler:
        return cls("choice", values=tuple(values), per=per)

    @classmethod
    def fixed(cls, dt: float, per: str = "sample") -> DtSampler:
        return cls("choice", values=(dt,), per=per)

    def describe(self) -> str:
        if self.kind == "choice":
            return "choice(" + ", ".join(format_ms(v) for v in self.values) + ")"
        return f"{self.kind}[{format_ms(self.low)}, {format_ms(self.high)}] per {self.per}"

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` continuous Δt draws (seconds), before snapping."""
        if self.kind == "loguniform":
            return np.exp(rng.uniform(np.log(self.low), np.log(self.high), size=n))
        if self.kind == "uniform":
            return rng.uniform(self.low, self.high, size=n)
        return np.asarray(self.values)[rng.integers(len(self.values), size=n)]


class SequenceSampler:
    """Seeded batches of sequences at mixed Δt from a Dataset's episodes, fully vectorised."""

    def __init__(self, ds: Dataset, episodes: np.ndarray | None, horizon: int, dt: DtSampler,
                 batch_size: int = 256, seed: int = 0) -> None:
        if dt.kind not in ("loguniform", "uniform", "choice") or dt.per not in ("sample", "episode", "period"):
            raise UserError(f"unknown Δt distribution {dt.kind!r} per {dt.per!r}")
        if dt.kind != "choice" and not 0 < dt.low <= dt.high:
            raise UserError(f"Δt range must satisfy 0 < low <= high (got {format_ms(dt.low)}, {format_ms(dt.high)})")
        self.ds, self.horizon, self.dt, self.batch_size = ds, horizon, dt, batch_size
        self.episodes = None if episodes is None else np.asarray(episodes, dtype=np.int64)
        self.rng = np.random.default_rng(seed)
        if dt.kind == "choice":
            ks = [ds.check_dt(v, horizon, self.episodes) for v in dt.values]
            k_hi = max(ks)
        else:
            k_hi = max(1, int(np.ceil(dt.high / ds.physics_dt)))
        self.flat, self.offsets = ds.starts_csr(horizon, self.episodes, min(k_hi, ds.max_k))
        counts = np.diff(self.offsets)
        available = np.flatnonzero(counts > 0)
        if dt.kind != "choice":
            lo = max(1, int(np.floor(dt.low / ds.physics_dt)))
            available = available[(available >= lo) & (available <= k_hi)]
        if len(available) == 0:
            raise UserError(f"{ds.path} has no exact sequences of {horizon} steps for Δt {dt.describe()}")
        self.available = available
        self._snap = _snap_table(available, int(self.offsets.shape[0]))
        self._episode_k = self._draw_episode_ks() if dt.per in ("episode", "period") else None

    def _episode_periods(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The episodes recorded at one control period within the distribution's range, and their periods."""
        from tawm_data.recording.schedule import period_of

        labels = self.ds.store.meta("schedule")
        ks = np.array([period_of(str(labels[e])) or 0 for e in ids], dtype=np.int64)
        allowed = [self.ds.k_of(v) for v in self.dt.values] if self.dt.kind == "choice" else self.available
        keep = np.isin(ks, allowed)
        if not keep.any():
            raise UserError(f"{self.ds.path} has no episode recorded at one control period in {self.dt.describe()}: "
                            "record one with --schedule period, or use --dt.per sample")
        return ids[keep], ks[keep]

    def _draw_episode_ks(self) -> dict:
        ids = np.arange(self.ds.n_episodes) if self.episodes is None else self.episodes
        if self.dt.per == "period":  # each episode at the period it was recorded at: every action fresh
            ids, ks = self._episode_periods(ids)
        else:
            ks = self.snap(self.dt.draw(self.rng, len(ids)))
        starts = [np.flatnonzero(self.ds.sequence_mask(int(k), self.horizon, np.array([e])))
                  for e, k in zip(ids, ks, strict=True)]
        keep = [i for i, s in enumerate(starts) if len(s)]
        return {"start": np.concatenate([starts[i] for i in keep]),
                "k": np.concatenate([np.full(len(starts[i]), ks[i]) for i in keep])}

    def snap(self, dts: np.ndarray) -> np.ndarray:
        """Continuous Δt draws -> the nearest k (in log Δt) with data."""
        k = np.clip(np.rint(np.asarray(dts) / self.ds.physics_dt).astype(np.int64), 1, len(self._snap) - 1)
        return self._snap[k]

    def sample_indices(self, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(start rows, k) of ``n`` samples."""
        n = n or self.batch_size
        if self._episode_k is not None:
            pick = self.rng.integers(len(self._episode_k["start"]), size=n)
            return self._episode_k["start"][pick], self._episode_k["k"][pick]
        k = self.snap(self.dt.draw(self.rng, n))
        lo, count = self.offsets[k], self.offsets[k + 1] - self.offsets[k]
        idx = lo + (self.rng.random(n) * count).astype(np.int64)
        return self.flat[idx].astype(np.int64), k

    def sample(self, n: int | None = None) -> Batch:
        start, k = self.sample_indices(n)
        return self.ds.gather(start, k, self.horizon)


def _snap_table(available: np.ndarray, size: int) -> np.ndarray:
    """For every k in [0, size), the available k nearest in log space."""
    ks = np.arange(max(size, int(available.max()) + 1))
    logs = np.log(np.maximum(ks, 1))[:, None]
    return available[np.argmin(np.abs(logs - np.log(available)[None, :]), axis=1)]
