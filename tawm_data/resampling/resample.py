"""Exact any-Δt resampling of a high-rate store (docs/design.md §5).

A transition at Δt = k·h is rows (i, i+k) of one episode inside one hold, i.e. ``rem[i] >= k``
where ``rem[i]`` counts the physics steps from row i on left in its hold; a sequence is L of them
back to back. Nothing is interpolated. Observations are the 39-D ones an agent at period Δt sees
(§3): frame, the frame Δt earlier, goal.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from tawm_data.common.errors import UserError
from tawm_data.common.observation import ACTION_DIM, OBS_DIM
from tawm_data.common.units import format_ms, steps_of
from tawm_data.storage.store import Store

STATIC_STD = 1e-4
"""A frame dimension whose training std is below this (0.1 mm, ~0.01° of a quaternion) is static:
left out of the evaluations' errors and the frame loss, whose std would score jitter (docs/decisions.md)."""


@dataclass(frozen=True)
class Split:
    """Episode ids of each split (never split by transition)."""

    train: np.ndarray
    val: np.ndarray
    test: np.ndarray


@dataclass
class Batch:
    """Sequences at one Δt per sample, time-major as in TD-MPC2's buffer (CPU tensors)."""

    obs: torch.Tensor  # (H+1, B, 39)
    action: torch.Tensor  # (H, B, 4)
    reward: torch.Tensor  # (H, B)
    success: torch.Tensor  # (H, B) bool
    dt: torch.Tensor  # (B,) seconds
    start: np.ndarray  # (B,) row of each sequence's first observation
    episode: np.ndarray  # (B,)
    reward_integral: torch.Tensor | None = None  # (H, B) ∫ r dt over each window: Σ of its k rows' rewards × h


class Dataset:
    """A store's rows in RAM with the indices that make resampling vectorised."""

    def __init__(self, store: Store) -> None:
        if store.n_episodes == 0:
            raise UserError(f"{store.path} holds no complete episode: record some with python -m tawm_data.collect")
        self.store, self.path = store, store.path
        self.task, self.physics_dt = store.task, store.physics_dt
        rows = store.load(("frame", "action", "hold", "reward", "success"))
        self.frame, self.action = rows["frame"], rows["action"]
        self.reward, self.success = rows["reward"], rows["success"]
        self.goal = store.meta("goal").astype(np.float32)
        self.policy = store.meta("policy")
        self.starts, self.ends = store.episode_starts(), store.episode_ends.astype(np.int64)
        lengths = self.ends - self.starts
        self.episode_of_row = np.repeat(np.arange(len(lengths), dtype=np.int32), lengths)
        self.rem = _remaining_in_hold(rows["hold"], self.episode_of_row)
        # running sum of the per-row rewards (an episode's first row, NaN, is never inside a window)
        self._reward_cumsum = np.concatenate([[0.0], np.cumsum(np.nan_to_num(self.reward), dtype=np.float64)])
        self.max_k = int(self.rem.max()) if len(self.rem) else 0
        self._csr: dict[tuple[int, int, bytes], tuple[np.ndarray, np.ndarray]] = {}

    @classmethod
    def load(cls, path: str | Path | Store) -> Dataset:
        store = path if isinstance(path, Store) else Store(path)
        return cls(store)

    obs_dim, action_dim = OBS_DIM, ACTION_DIM

    @property
    def n_episodes(self) -> int:
        return len(self.starts)

    @property
    def fingerprint(self) -> str:
        """sha256 identifying the store's contents (from its manifest when it has one)."""
        manifest = self.store.attrs.get("manifest") or self.store.digests()
        payload = json.dumps({"task": self.task, "h": self.physics_dt, "manifest": manifest}, sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()

    # -- what exists -------------------------------------------------------------------------
    def k_of(self, dt: float) -> int:
        """Steps of h in ``dt``; refuses a Δt that is not a multiple of h."""
        return steps_of(dt, self.physics_dt)

    def sequence_mask(self, k: int, length: int = 1, episodes: np.ndarray | None = None) -> np.ndarray:
        """Rows where a sequence of ``length`` exact Δt-steps of k physics steps starts."""
        valid = sequence_starts(self.rem, k, length)
        if episodes is not None:
            valid &= np.isin(self.episode_of_row, episodes)
        return valid

    def count(self, dt: float, length: int = 1, episodes: np.ndarray | None = None) -> int:
        """Exact transitions (length 1) or sequences of ``length`` steps at ``dt``."""
        return int(self.sequence_mask(self.k_of(dt), length, episodes).sum())

    def check_dt(self, dt: float, length: int = 1, episodes: np.ndarray | None = None) -> int:
        """k for ``dt`` if the store has exact data there, else a UserError naming the nearest."""
        k = self.k_of(dt)
        if k <= self.max_k and self.sequence_mask(k, length, episodes).any():
            return k
        have = [j for j in range(1, self.max_k + 1) if self.sequence_mask(j, length, episodes).any()]
        what = "transitions" if length == 1 else f"sequences of {length} steps"
        if not have:
            raise UserError(f"{self.path} has no exact {what} at any Δt; record longer episodes")
        near = sorted(have, key=lambda j: abs(np.log(j / k)))[:2]
        raise UserError(f"{self.path} has no exact {what} at Δt = {format_ms(dt)}; nearest that work: "
                        + ", ".join(format_ms(j * self.physics_dt) for j in sorted(near)))

    # -- splits -------------------------------------------------------------------------------
    def kinds(self) -> np.ndarray:
        """Behaviour kind of each episode (docs/design.md §4 ``meta/policy``: random, medium, expert, ...)."""
        return np.asarray([str(p) for p in self.policy])

    def split(self, fractions: tuple[float, float, float] = (0.8, 0.1, 0.1), seed: int = 0, *,
              stratify: bool = True, every_kind: bool = False, min_val: int = 0) -> Split:
        """Train/val/test episode ids by a seeded permutation cut by ``fractions``; ``stratify``
        cuts each ``meta/policy`` kind alike (one permutation when too small), ``every_kind`` refuses
        a non-empty split missing a kind, ``min_val`` a validation split with fewer episodes."""
        if len(fractions) != 3 or min(fractions) < 0 or abs(sum(fractions) - 1) > 1e-6:
            raise UserError(f"split fractions must be three numbers >= 0 summing to 1, got {fractions}")
        rng = np.random.default_rng(seed)
        parts = _cut(rng.permutation(self.n_episodes), fractions, self.n_episodes >= 3)
        if stratify:
            kinds = self.kinds()
            by_kind = {k: _cut(rng.permutation(np.flatnonzero(kinds == k)), fractions, int((kinds == k).sum()) >= 3)
                       for k in sorted(set(kinds))}
            joined = [np.concatenate([p[i] for p in by_kind.values()]) for i in range(3)]
            if self.n_episodes < 3 or all(len(j) > 0 or f == 0 for j, f in zip(joined, fractions, strict=True)):
                parts = joined
            if every_kind:
                self._check_every_kind(by_kind, fractions)
        out = Split(*(np.sort(p).astype(np.int64) for p in parts))
        if len(out.val) < min_val:
            raise UserError(f"{self.path}: the validation split has {len(out.val)} episode(s), fewer than {min_val}; "
                            "record more episodes (python -m tawm_data.collect --episodes N) or give validation "
                            "a larger fraction")
        return out

    def _check_every_kind(self, by_kind: dict[str, list[np.ndarray]], fractions) -> None:
        for kind, parts in by_kind.items():
            for name, part, f in zip(("train", "validation", "test"), parts, fractions, strict=True):
                if f > 0 and len(part) == 0:
                    n = sum(len(p) for p in parts)
                    raise UserError(f"{self.path}: behaviour '{kind}' has {n} episode(s), too few to appear in the "
                                    f"{name} split; record more episodes (python -m tawm_data.collect --episodes N)")

    # -- gathers --------------------------------------------------------------------------------
    def obs_at(self, rows: np.ndarray, k: np.ndarray) -> np.ndarray:
        """39-D observations at ``rows`` as seen at period k·h (broadcasting)."""
        ep = self.episode_of_row[rows]
        prev = np.maximum(rows - k, self.starts[ep])
        return np.concatenate([self.frame[rows], self.frame[prev], self.goal[ep]], axis=-1)

    def gather(self, start: np.ndarray, k: np.ndarray, horizon: int) -> Batch:
        """Sequences of ``horizon`` steps at k·h from ``start`` rows (one k per sample)."""
        start, k = np.asarray(start, dtype=np.int64), np.asarray(k, dtype=np.int64)
        steps = np.arange(horizon + 1)
        rows = start[None, :] + steps[:, None] * k[None, :]  # (H+1, B)
        obs = self.obs_at(rows, k[None, :])
        act_rows, next_rows = rows[:-1], rows[1:]
        return Batch(
            obs=torch.from_numpy(obs.astype(np.float32, copy=False)),
            action=torch.from_numpy(self.action[act_rows]),
            reward=torch.from_numpy(self.reward[next_rows]),
            success=torch.from_numpy(self.success[next_rows]),
            dt=torch.from_numpy((k * self.physics_dt).astype(np.float32)),
            start=start,
            episode=self.episode_of_row[start],
            reward_integral=torch.from_numpy(((self._reward_cumsum[next_rows + 1] - self._reward_cumsum[act_rows + 1])
                                              * self.physics_dt).astype(np.float32)),
        )

    def starts_csr(self, length: int, episodes: np.ndarray | None, k_max: int) -> tuple[np.ndarray, np.ndarray]:
        """Valid sequence starts for every k <= k_max, concatenated, with offsets (cached)."""
        key = (length, k_max, b"" if episodes is None else np.asarray(episodes, dtype=np.int64).tobytes())
        if key not in self._csr:
            parts = [np.zeros(0, dtype=np.int32)] + [
                np.flatnonzero(self.sequence_mask(k, length, episodes)).astype(np.int32) for k in range(1, k_max + 1)
            ]
            counts = np.array([len(p) for p in parts], dtype=np.int64)
            offsets = np.concatenate([[0], np.cumsum(counts)])
            self._csr[key] = (np.concatenate(parts), offsets)
        return self._csr[key]


def sequence_starts(rem: np.ndarray, k: int, length: int = 1) -> np.ndarray:
    """Mask of rows where ``length`` consecutive k-step windows each lie inside one hold, given
    ``rem``, the physics steps left in each row's hold (an episode's last row: 0)."""
    ok = rem >= k
    valid = ok.copy()
    for m in range(1, length):
        shift = m * k
        if shift >= len(ok):
            valid[:] = False
            break
        valid[:-shift] &= ok[shift:]
        valid[-shift:] = False
    return valid


def _cut(order: np.ndarray, fractions, at_least_one: bool) -> list[np.ndarray]:
    """``order`` cut into train/val/test by ``fractions`` (rounded; with ``at_least_one`` every
    non-empty fraction gets an episode)."""
    n = len(order)
    n_val, n_test = int(round(fractions[1] * n)), int(round(fractions[2] * n))
    if at_least_one:
        n_val, n_test = max(n_val, fractions[1] > 0), max(n_test, fractions[2] > 0)
    n_train = max(n - n_val - n_test, 0)
    n_val = min(n_val, n - n_train)
    return [order[:n_train], order[n_train : n_train + n_val], order[n_train + n_val :]]


def _remaining_in_hold(hold: np.ndarray, episode_of_row: np.ndarray) -> np.ndarray:
    """Steps from each row to the end of its hold segment (0 on episodes' last rows)."""
    n = len(hold)
    if n == 0:
        return np.zeros(0, dtype=np.int32)
    key_change = np.ones(n, dtype=bool)
    key_change[1:] = (hold[1:] != hold[:-1]) | (episode_of_row[1:] != episode_of_row[:-1])
    run_start = np.flatnonzero(key_change)
    run_end = np.append(run_start[1:], n)
    run_of_row = np.repeat(np.arange(len(run_start)), run_end - run_start)
    rem = (run_end[run_of_row] - np.arange(n)).astype(np.int32)
    rem[hold < 0] = 0
    return rem


__all__ = ["Batch", "Dataset", "Split"]
