"""The Zarr store of docs/design.md §4: one group per recording of one task, time-major rows.

Opening checks the schema, the keys and the visible episodes' rows. An episode is visible once its
end is in ``meta/episode_ends``, written last; rows past it are never read. A store is built aside
and renamed into place. Checked readers verify each array's invariants and sha256 on first read;
verify, inspect and ``collect --resume`` open with ``checked=False``.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zarr
from zarr.codecs import ZstdCodec

from tawm_data.common.errors import UserError
from tawm_data.common.observation import ACTION_DIM, FRAME_DIM
from tawm_data.storage.invariants import array_problems, meta_problems

SCHEMA = "tawm-store/1"
ACTION_SEMANTICS = "velocity-zoh/1"
ROW_CHUNK = 1 << 15
META_CHUNK = 1 << 12
DATA_KEYS = ("sim_state", "frame", "action", "time", "hold", "reward", "success")
META_KEYS = ("episode_ends", "rand_vec", "seed", "policy", "success", "behaviour", "schedule", "episode_index", "goal")
_COMPRESSORS = (ZstdCodec(level=3, checksum=True),)


@dataclass(frozen=True)
class Layout:
    """Shapes a store is created with."""

    state_size: int
    rand_vec_size: int


def _data_specs(layout: Layout) -> dict[str, tuple[tuple[int, ...], Any, Any]]:
    return {
        "sim_state": ((layout.state_size,), "f8", np.nan),
        "frame": ((FRAME_DIM,), "f4", np.nan),
        "action": ((ACTION_DIM,), "f4", np.nan),
        "time": ((), "f8", np.nan),
        "hold": ((), "i8", -1),
        # Beyond the contract: Meta-World's reward and success for arriving at the row.
        "reward": ((), "f4", np.nan),
        "success": ((), "bool", False),
    }


def _meta_specs(layout: Layout) -> dict[str, tuple[tuple[int, ...], Any, Any]]:
    # episode_ends' fill value 0 can never be a valid end: a resize that was interrupted before
    # its chunk was written leaves an invalid entry, which the valid-prefix rule hides.
    return {
        "episode_ends": ((), "i8", 0),
        "rand_vec": ((layout.rand_vec_size,), "f8", np.nan),
        "seed": ((), "i8", -1),
        "policy": ((), str, ""),
        "success": ((), "bool", False),
        "behaviour": ((), str, ""),
        "schedule": ((), str, ""),
        "episode_index": ((), "i8", -1),
        "goal": ((3,), "f8", np.nan),  # the observation's goal block (Meta-World's _target_pos)
    }


class Store:
    """A tawm store opened for reading (``mode="r"``) or appending (``mode="a"``)."""

    def __init__(self, path: str | Path, mode: str = "r", checked: bool = True) -> None:
        self.path = Path(path)
        if not (self.path / "zarr.json").exists():
            raise UserError(f"{self.path} is not a tawm store (no zarr.json); record one with python -m tawm_data.collect")
        try:
            self.root = zarr.open_group(str(self.path), mode="r+" if mode == "a" else "r")
        except Exception as err:  # zarr raises several types for unreadable metadata
            raise UserError(f"{self.path} cannot be opened as a Zarr v3 group ({err}); re-record it") from None
        schema = self.root.attrs.get("schema")
        if schema != SCHEMA:
            raise UserError(
                f"{self.path} has schema {schema!r}, this tawm reads {SCHEMA!r}; "
                "re-record it with this version or use the tawm release that wrote it"
            )
        missing = [f"data/{k}" for k in DATA_KEYS if f"data/{k}" not in self.root] + [
            f"meta/{k}" for k in META_KEYS if f"meta/{k}" not in self.root
        ]
        if missing:
            raise UserError(f"{self.path} lacks {', '.join(missing)}; it is not a complete tawm store")
        self.mode, self.checked, self._sound = mode, checked and mode == "r", set()
        try:
            self.episode_ends = self._visible_ends()
        except Exception as err:  # a damaged chunk fails its zstd checksum
            raise UserError(f"{self.path}: meta/episode_ends cannot be read ({type(err).__name__}); the store is "
                            "damaged: re-record it with python -m tawm_data.collect --overwrite") from None

    # -- creation -------------------------------------------------------------------------
    @classmethod
    def create(cls, path: str | Path, layout: Layout, attrs: dict[str, Any]) -> Store:
        """Create an empty store at ``path`` (which must not exist) with root ``attrs``.

        It is built under a hidden name beside ``path`` and renamed into place when complete."""
        path = Path(path)
        aside = staging_path(path)
        if aside.exists():  # left by a run killed while creating this store
            shutil.rmtree(aside)
        root = zarr.open_group(str(aside), mode="w-")
        for key, (shape, dtype, fill) in _data_specs(layout).items():
            root.create_array(f"data/{key}", shape=(0, *shape), dtype=dtype, chunks=(ROW_CHUNK, *shape),
                              fill_value=fill, compressors=_COMPRESSORS)
        for key, (shape, dtype, fill) in _meta_specs(layout).items():
            root.create_array(f"meta/{key}", shape=(0, *shape), dtype=dtype, chunks=(META_CHUNK, *shape),
                              fill_value=fill, compressors=_COMPRESSORS)
        root.attrs.update({"schema": SCHEMA, "action_semantics": ACTION_SEMANTICS, **attrs})
        os.rename(aside, path)
        return cls(path, mode="a")

    # -- reading --------------------------------------------------------------------------
    def _visible_ends(self) -> np.ndarray:
        ends = np.asarray(self.root["meta/episode_ends"][:], dtype=np.int64)
        n_meta = min(self.root[f"meta/{k}"].shape[0] for k in META_KEYS)
        n_rows = min(self.root[f"data/{k}"].shape[0] for k in DATA_KEYS)
        prev, n = 0, 0
        for end in ends[:n_meta]:
            if end <= prev or end > n_rows:
                break
            prev, n = int(end), n + 1
        return ends[:n]

    @property
    def attrs(self) -> dict[str, Any]:
        return self.root.attrs.asdict()

    @property
    def n_episodes(self) -> int:
        return len(self.episode_ends)

    @property
    def n_rows(self) -> int:
        return int(self.episode_ends[-1]) if self.n_episodes else 0

    @property
    def physics_dt(self) -> float:
        return float(self.root.attrs["physics_dt"])

    @property
    def task(self) -> str:
        return str(self.root.attrs["task"])

    def episode_starts(self) -> np.ndarray:
        return np.concatenate([[0], self.episode_ends[:-1]]).astype(np.int64)[: self.n_episodes]

    def read(self, name: str) -> np.ndarray:
        """The visible part of array ``name`` ("data/frame", "meta/seed"), unchecked."""
        return self.root[name][: self.n_rows if name.startswith("data/") else self.n_episodes]

    def data(self, key: str) -> np.ndarray:
        """All visible rows of ``data/<key>``, loaded into memory (checked when ``checked``)."""
        return self._checked(f"data/{key}", self.read(f"data/{key}"))

    def meta(self, key: str) -> np.ndarray:
        """The visible episodes' ``meta/<key>`` (checked when ``checked``)."""
        return self._checked(f"meta/{key}", self.read(f"meta/{key}"))

    def _checked(self, name: str, values: np.ndarray) -> np.ndarray:
        """``values`` if they keep the invariants and match the manifest, else a one-line UserError."""
        if not self.checked or name in self._sound:
            return values
        manifest = self.root.attrs.get("manifest")
        if manifest is None:
            raise UserError(f"{self.path} has no sha256 manifest: its collection did not finish; finish it with "
                            "python -m tawm_data.collect --resume (same arguments) before using it")
        group, _, key = name.partition("/")
        problems = array_problems(key, values, self.episode_ends) if group == "data" else meta_problems(key, values)
        for key, arr in ((name, values), ("meta/episode_ends", self.episode_ends)):
            if manifest.get(key) != _sha256(arr):
                problems.append(f"{key} does not match its sha256 in the manifest")
        if problems:
            raise UserError(f"{self.path} is damaged: {problems[0]}; see python -m tawm_data.verify {self.path}, "
                            "then re-record it (python -m tawm_data.collect --overwrite)")
        self._sound.add(name)
        return values

    def load(self, keys: Iterable[str] = DATA_KEYS) -> dict[str, np.ndarray]:
        """The visible rows of the given data keys, in RAM (random gathers from disk are slow)."""
        return {k: self.data(k) for k in keys}

    # -- writing --------------------------------------------------------------------------
    def truncate_to_visible(self) -> None:
        """Drop whatever an interrupted write left past the last visible episode."""
        self._require_append()
        for key in DATA_KEYS:
            arr = self.root[f"data/{key}"]
            if arr.shape[0] != self.n_rows:
                arr.resize((self.n_rows, *arr.shape[1:]))
        for key in META_KEYS:
            arr = self.root[f"meta/{key}"]
            if arr.shape[0] != self.n_episodes:
                arr.resize((self.n_episodes, *arr.shape[1:]))

    def append(self, episode: Any) -> None:
        """Write one episode's rows and meta entries, then make it visible."""
        self._require_append()
        start, e = self.n_rows, self.n_episodes
        stop = start + episode.n_rows
        for key in DATA_KEYS:
            arr = self.root[f"data/{key}"]
            arr.resize((stop, *arr.shape[1:]))
            arr[start:stop] = getattr(episode, "success_row" if key == "success" else key)
        values = {"rand_vec": episode.rand_vec, "seed": episode.seed, "policy": episode.policy,
                  "success": episode.success, "behaviour": episode.behaviour, "schedule": episode.schedule,
                  "episode_index": episode.index, "goal": episode.goal}
        for key, value in values.items():
            arr = self.root[f"meta/{key}"]
            arr.resize((e + 1, *arr.shape[1:]))
            arr[e] = value
        ends = self.root["meta/episode_ends"]
        ends.resize((e + 1,))
        ends[e] = stop
        self.episode_ends = np.append(self.episode_ends, stop)

    def set_attrs(self, **attrs: Any) -> None:
        self._require_append()
        self.root.attrs.update(attrs)

    def _require_append(self) -> None:
        if self.mode != "a":
            raise RuntimeError("store opened read-only")

    # -- integrity ------------------------------------------------------------------------
    def digests(self, rows: dict[str, np.ndarray] | None = None) -> dict[str, str]:
        """sha256 of every array's visible contents (C order bytes; strings as UTF-8 JSON);
        ``rows``: data arrays already read (not read again)."""
        out = {}
        for key in DATA_KEYS:
            out[f"data/{key}"] = _sha256(rows[key] if rows else self.read(f"data/{key}"))
        for key in META_KEYS:
            out[f"meta/{key}"] = _sha256(self.read(f"meta/{key}"))
        return out

    def write_manifest(self, rows: dict[str, np.ndarray] | None = None) -> None:
        self.set_attrs(manifest=self.digests(rows))


def staging_path(path: Path) -> Path:
    """Where a store is built before it is renamed to ``path``."""
    return path.with_name(f".{path.name}.creating")


def _sha256(values: np.ndarray) -> str:
    if values.dtype.kind in "OTU":
        payload = json.dumps([str(v) for v in values]).encode()
    else:
        payload = np.ascontiguousarray(values).tobytes()
    return hashlib.sha256(payload).hexdigest()
