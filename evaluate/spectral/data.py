"""Signals for the spectral analysis: a store's frames cut into episodes, with names and groups.

The frame is docs/design.md §3's; a one-object task's zero object-2 dimensions carry no power.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tawm_data.common.errors import UserError
from tawm_data.storage.store import Store

DIMS = ("hand_x", "hand_y", "hand_z", "gripper",
        "obj1_x", "obj1_y", "obj1_z", "obj1_qw", "obj1_qx", "obj1_qy", "obj1_qz",
        "obj2_x", "obj2_y", "obj2_z", "obj2_qw", "obj2_qx", "obj2_qy", "obj2_qz")
GROUPS = {"hand": (0, 1, 2), "gripper": (3,), "object": tuple(range(4, 18))}
_QUATS = (slice(7, 11), slice(14, 18))


@dataclass
class Recording:
    """One task's episodes at physics step ``h``: what the analysis needs from its stores."""

    task: str
    h: float
    episodes: list[np.ndarray]
    """Per episode, (T_i, D) float64, one row every h."""
    behaviour: np.ndarray
    """(E,) behaviour kind of each episode (``random``, ``random-ou``, ``medium``, ``expert``, ...)."""
    dims: tuple[str, ...] = DIMS
    groups: dict[str, tuple[int, ...]] = field(default_factory=lambda: dict(GROUPS))
    """Physical group name → column indices into ``dims``."""
    sources: list[dict] = field(default_factory=list)
    """Where the episodes came from (path, manifest digests), for provenance."""

    @property
    def n_episodes(self) -> int:
        return len(self.episodes)

    def group_of(self) -> dict[int, str]:
        return {j: g for g, cols in self.groups.items() for j in cols}


def continuous_quaternions(frames: np.ndarray) -> np.ndarray:
    """Flip quaternion signs so consecutive rows share a hemisphere (a flip would be broadband power)."""
    out = frames.copy()
    for sl in _QUATS:
        q = out[:, sl]
        dots = np.einsum("ij,ij->i", q[1:], q[:-1])
        parity = np.concatenate([[0], np.cumsum(dots < 0)]) % 2
        out[:, sl] = q * np.where(parity == 1, -1.0, 1.0)[:, None]
    return out


def _behaviours(store: Store) -> np.ndarray:
    kinds = np.asarray(store.meta("behaviour"), dtype=object)
    policy = np.asarray(store.meta("policy"), dtype=object)
    # Stores without the behaviour key's values fall back to the contract's meta/policy.
    return np.array([str(b) if str(b) else str(p) for b, p in zip(kinds, policy, strict=True)], dtype=object)


def load_store(path: str | Path) -> Recording:
    """A store's frames as float64 episodes (quaternions made sign-continuous)."""
    store = Store(path)
    if store.n_episodes == 0:
        raise UserError(f"{path} has no complete episode; record one with python -m tawm_data.collect")
    frames = np.asarray(store.data("frame"), dtype=np.float64)
    starts, ends = store.episode_starts(), store.episode_ends
    episodes = [continuous_quaternions(frames[s:e]) for s, e in zip(starts, ends, strict=True)]
    source = {"path": str(Path(path).resolve()), "task": store.task, "physics_dt": store.physics_dt,
              "n_episodes": store.n_episodes, "manifest": store.attrs.get("manifest")}
    return Recording(task=store.task, h=store.physics_dt, episodes=episodes,
                     behaviour=_behaviours(store), sources=[source])


def by_task(paths: list[Path]) -> dict[str, Recording]:
    """Open every store and pool the episodes of stores that record the same task."""
    out: dict[str, Recording] = {}
    for path in paths:
        rec = load_store(path)
        if rec.task not in out:
            out[rec.task] = rec
            continue
        have = out[rec.task]
        if abs(have.h - rec.h) > 1e-12:
            raise UserError(f"{path} records {rec.task} at h = {rec.h * 1e3:g} ms but another store has "
                            f"h = {have.h * 1e3:g} ms; spectra at different h cannot be pooled: pass one of them")
        have.episodes += rec.episodes
        have.behaviour = np.concatenate([have.behaviour, rec.behaviour])
        have.sources += rec.sources
    return out
