"""The store's invariants (docs/design.md §4) and its sha256 manifest, checked row by row."""

from __future__ import annotations

import numpy as np

from tawm_data.common.errors import UserError
from tawm_data.storage.invariants import array_problems, meta_problems
from tawm_data.storage.store import DATA_KEYS, META_KEYS, Store


def check_rows(store: Store, rows: dict[str, np.ndarray]) -> list[str]:
    """Problems with the visible rows: each is one sentence naming the array and the episode."""
    problems = []
    h = store.physics_dt
    starts, ends = store.episode_starts(), store.episode_ends
    time, hold, action, state = rows["time"], rows["hold"], rows["action"], rows["sim_state"]
    for key, arr in rows.items():
        if len(arr) != store.n_rows:
            problems.append(f"data/{key} has {len(arr)} visible rows, episode_ends says {store.n_rows}")
    if problems:
        return problems
    if not np.array_equal(state[:, 0], time):
        problems.append("data/time differs from the simulator time in data/sim_state")
    for key, arr in rows.items():
        problems += array_problems(key, arr, ends)
    for e, (a, b) in enumerate(zip(starts, ends, strict=True)):
        t = time[a:b]
        if t[0] != 0.0 or not np.allclose(np.diff(t), h, rtol=0, atol=1e-9):
            problems.append(f"episode {e}: data/time does not start at 0 and advance by h = {h}")
        hd = hold[a : b - 1]
        if len(hd) and (hd[0] != 0 or np.any(np.diff(hd) < 0) or np.any(np.diff(hd) > 1)):
            problems.append(f"episode {e}: data/hold ids are not contiguous from 0")
        act = action[a : b - 1]
        same_hold = np.diff(hd) == 0
        if np.any(same_hold & np.any(act[1:] != act[:-1], axis=1)):
            problems.append(f"episode {e}: the action changes inside a hold segment")
    return problems


def _invariants(store: Store, rows: dict[str, np.ndarray], meta: dict[str, np.ndarray]) -> list[str]:
    return check_rows(store, rows) + [p for key, values in meta.items() for p in meta_problems(key, values)]


def verify(store: Store, unfinished_ok: bool = False) -> list[str]:
    """Every problem found: invariants, unreadable chunks, and the manifest's digests.

    ``unfinished_ok``: a store without a manifest (collection interrupted) is not a problem by itself."""
    try:
        rows = {key: store.read(f"data/{key}") for key in DATA_KEYS}  # unchecked: report, not refuse
        meta = {key: store.read(f"meta/{key}") for key in META_KEYS}
    except Exception as err:  # a corrupted chunk fails to decode (zstd checksum)
        return [f"a chunk cannot be read: {type(err).__name__}: {err}"]
    problems = _invariants(store, rows, meta)
    manifest = store.attrs.get("manifest")
    if manifest is None:
        if not unfinished_ok:
            problems.append("no sha256 manifest: the collection did not finish (run collect --resume)")
        return problems
    for key, digest in store.digests(rows).items():
        if manifest.get(key) != digest:
            problems.append(f"{key} does not match its sha256 in the manifest (the data changed after collection)")
    return problems


def seal(store: Store) -> None:
    """Write the manifest, but only over rows that keep every invariant (else a UserError)."""
    rows = {key: store.read(f"data/{key}") for key in DATA_KEYS}
    problems = _invariants(store, rows, {key: store.read(f"meta/{key}") for key in META_KEYS})
    if problems:
        raise UserError(f"{store.path} does not verify after collection ({problems[0]}); no manifest was "
                        "written: re-record it with python -m tawm_data.collect --overwrite")
    store.write_manifest(rows)
