"""HDF5 exports with h5py: D4RL-style transitions at Δt, and the whole store with its reverse import.

A D4RL file holds ``observations``, ``actions``, ``rewards``, ``terminals``, ``timeouts``,
``next_observations``, ``dt`` and ``infos/{success,episode,row}``, chains back to back
(:mod:`tawm_data.exports.layout`), with the provenance as JSON attributes. A store file holds every
``data/<key>`` and ``meta/<key>`` and the root attributes in ``store_attrs``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import zarr

from tawm_data.common.errors import UserError
from tawm_data.common.observation import ACTION_DIM, OBS_DIM
from tawm_data.common.units import format_ms
from tawm_data.exports.layout import describe
from tawm_data.resampling.chains import chains, whole_episodes
from tawm_data.resampling.resample import Dataset
from tawm_data.storage.store import DATA_KEYS, META_CHUNK, META_KEYS, ROW_CHUNK, Layout, Store

STORE_FORMAT = "tawm-store-hdf5/1"
# gzip is the filter every HDF5 reader has; level 1 with shuffle is fast and still shrinks floats.
_FILTER = {"compression": "gzip", "compression_opts": 1, "shuffle": True}


# -- D4RL ----------------------------------------------------------------------------------------
def selected_chains(ds: Dataset, k: int, shape: str, min_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(first row, Δt-steps) of the chains an export of ``shape`` holds at Δt = k·h."""
    start, steps = whole_episodes(ds, k) if shape == "episodes" else chains(ds, k)
    keep = steps >= min_steps
    return start[keep], steps[keep]


def _rows(start: np.ndarray, steps: np.ndarray, k: int, final: bool) -> tuple[np.ndarray, np.ndarray]:
    """Observation rows of every chain, back to back (with its final observation when ``final``),
    and a mask of each chain's last row."""
    per = steps + final
    first = np.repeat(np.cumsum(per) - per, per)
    step = np.arange(int(per.sum()), dtype=np.int64) - first
    rows = np.repeat(start, per) + k * step
    last = np.zeros(len(rows), dtype=bool)
    last[np.cumsum(per) - 1] = True
    return rows, last


def write_d4rl(ds: Dataset, ks: list[int], path: Path, min_steps: int, prov: dict[str, Any],
               shape: str = "transitions") -> str:
    """Rows of ``shape`` (tawm_data.exports.layout) at every k of ``ks`` in one D4RL-style HDF5 file."""
    final = shape != "transitions"
    parts = [(k, *_rows(*selected_chains(ds, k, shape, min_steps), k, final)) for k in ks]
    n = sum(len(rows) for _, rows, _ in parts)
    specs = {"observations": ((OBS_DIM,), "f4"), "next_observations": ((OBS_DIM,), "f4"),
             "actions": ((ACTION_DIM,), "f4"), "rewards": ((), "f4"), "terminals": ((), "bool"),
             "timeouts": ((), "bool"), "dt": ((), "f8"), "infos/success": ((), "bool"),
             "infos/episode": ((), "i8"), "infos/row": ((), "i8")}
    with h5py.File(path, "w-") as f:
        out = {key: f.create_dataset(key, shape=(n, *shape_), dtype=dtype, **_FILTER)
               for key, (shape_, dtype) in specs.items()}
        at = 0
        for k, rows, last in parts:  # one Δt at a time keeps memory to one Δt's transitions
            step = ~last if final else np.ones(len(rows), dtype=bool)  # rows that start a transition
            nxt, sl = np.where(step, rows + k, rows), slice(at, at + len(rows))
            out["observations"][sl] = ds.obs_at(rows, k)
            out["next_observations"][sl] = ds.obs_at(nxt, k)
            out["actions"][sl] = np.where(step[:, None], ds.action[rows], 0.0)
            out["rewards"][sl] = np.where(step, ds.reward[nxt], 0.0)
            out["terminals"][sl] = False  # Meta-World has no terminal states; chains end by timeout
            out["timeouts"][sl] = last
            out["dt"][sl] = k * ds.physics_dt
            out["infos/success"][sl] = ds.success[nxt] & step
            out["infos/episode"][sl] = ds.episode_of_row[rows]
            out["infos/row"][sl] = rows
            at += len(rows)
        f.attrs.update({"task": ds.task, "physics_dt": ds.physics_dt, "dt_values": [k * ds.physics_dt for k in ks],
                        **describe(shape, "d4rl"), "tawm_provenance": json.dumps(prov)})
    dts = ", ".join(format_ms(k * ds.physics_dt) for k in ks)
    transitions = sum(int((~last).sum()) if final else len(rows) for _, rows, last in parts)
    return (f"d4rl file ({shape}): {n} rows, {transitions} transitions at {dts}, "
            f"{sum(int(p[2].sum()) for p in parts)} episodes")


# -- the whole store -------------------------------------------------------------------------------
def _arrays(store: Store) -> dict[str, np.ndarray]:
    """Every array of the store (contract keys and any added beside them), visible part only."""
    out = {}
    for group, n in (("data", store.n_rows), ("meta", store.n_episodes)):
        for key in sorted(store.root[group].array_keys()):
            out[f"{group}/{key}"] = store.root[f"{group}/{key}"][:n]
    return out


def write_store_hdf5(store: Store, path: Path) -> str:
    """The whole store in one HDF5 file; returns a summary line."""
    with h5py.File(path, "w-") as f:
        for name, values in _arrays(store).items():
            if values.dtype.kind in "OTU":  # NumPy's StringDType (zarr's str) has kind "T"
                f.create_dataset(name, data=[str(v) for v in values], dtype=h5py.string_dtype())
            else:
                f.create_dataset(name, data=values, **(_FILTER if values.size else {}))
        f.attrs["format"] = STORE_FORMAT
        f.attrs["store_attrs"] = json.dumps(store.attrs)
    return f"hdf5 file: whole store, {store.n_episodes} episodes, {store.n_rows} rows"


def check_store_hdf5(path: Path | None) -> None:
    """Refuse a file that is missing or was not written by ``--format hdf5``."""
    if path is None or not path.is_file():
        raise UserError(f"{path} is not a file: give an HDF5 file written by --format hdf5")
    if not h5py.is_hdf5(path):
        raise UserError(f"{path} is not an HDF5 file: give one written by --format hdf5")
    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != STORE_FORMAT:
            raise UserError(f"{path} is not a tawm store export ({STORE_FORMAT}): "
                            "export one with --format hdf5")
        missing = [f"{g}/{k}" for g, keys in (("data", DATA_KEYS), ("meta", META_KEYS)) for k in keys
                   if f"{g}/{k}" not in f]
        if missing:
            raise UserError(f"{path} lacks {', '.join(missing)}: export it again with --format hdf5")


def read_store_hdf5(path: Path, out: Path) -> str:
    """Rebuild the store written by :func:`write_store_hdf5` at ``out``; returns a summary line.

    Arrays are written whole (one write each, not episode by episode), and ``meta/episode_ends``
    last, so the store's visibility rule holds even if the import is interrupted.
    """
    with h5py.File(path, "r") as f:
        attrs = json.loads(f.attrs["store_attrs"])
        layout = Layout(state_size=f["data/sim_state"].shape[1], rand_vec_size=f["meta/rand_vec"].shape[1])
        store = Store.create(out, layout, attrs)
        names = [f"{g}/{k}" for g in ("data", "meta") for k in f[g]]
        for name in sorted(names, key=lambda n: n == "meta/episode_ends"):
            src = f[name]
            values = src.asstr()[:] if h5py.check_string_dtype(src.dtype) else src[:]
            _write_array(store.root, name, values)
    return f"{len(names)} arrays"


def _write_array(root: zarr.Group, name: str, values: np.ndarray) -> None:
    if name not in root:  # a key beside the contract's: same chunking and codecs as its group
        sibling = root["data/frame" if name.startswith("data/") else "meta/seed"]
        chunk = ROW_CHUNK if name.startswith("data/") else META_CHUNK
        dtype = str if values.dtype.kind in "OTU" else values.dtype
        root.create_array(name, shape=(0, *values.shape[1:]), dtype=dtype, chunks=(chunk, *values.shape[1:]),
                          compressors=sibling.compressors)
    arr = root[name]
    arr.resize(values.shape)
    if len(values):
        arr[:] = values
