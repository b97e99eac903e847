import json

import mujoco
import numpy as np
import pytest
import zarr

from tawm_data.common.errors import UserError
from tawm_data.recording.physics import STATE_SPEC
from tawm_data.recording.tasks import make_env
from tawm_data.storage.integrity import check_rows, verify
from tawm_data.storage.store import DATA_KEYS, Store
from tests.conftest import TINY_LENGTH_S


def test_store_layout_is_the_design_contract(tiny_store):
    store = Store(tiny_store)
    attrs = store.attrs
    assert attrs["schema"] == "tawm-store/1" and attrs["action_semantics"] == "velocity-zoh/1"
    assert attrs["task"] == "lever-pull-v3" and attrs["physics_dt"] == 0.0005
    assert set(attrs["versions"]) >= {"tawm", "metaworld", "mujoco", "numpy"}
    n = store.n_rows
    size = mujoco.mj_stateSize(make_env("lever-pull-v3").model, attrs["state_spec"])
    assert attrs["state_spec"] == STATE_SPEC
    assert store.data("sim_state").shape == (n, size) and store.data("sim_state").dtype == np.float64
    assert store.data("frame").shape == (n, 18) and store.data("frame").dtype == np.float32
    assert store.data("action").shape == (n, 4) and store.data("hold").dtype == np.int64
    ends = store.episode_ends
    assert ends[-1] == n and np.all(np.diff(store.episode_starts()) > 0)
    lengths = np.diff(np.concatenate([[0], ends]))
    assert np.all(lengths == round(TINY_LENGTH_S / 0.0005) + 1)  # T steps of 0.5 ms, T + 1 rows
    assert set(store.meta("policy")) <= {"random", "medium", "expert"}
    assert store.meta("success").dtype == bool and verify(store) == []


def test_each_episode_success_is_any_row_success(tiny_store):
    store = Store(tiny_store)
    per_row = store.data("success")
    for e, (a, b) in enumerate(zip(store.episode_starts(), store.episode_ends, strict=True)):
        assert store.meta("success")[e] == per_row[a:b].any()


def test_schema_version_is_checked_with_a_clear_message(tmp_path, tiny_store):
    g = zarr.open_group(str(tmp_path / "s.zarr"), mode="w")
    g.attrs["schema"] = "tawm-store/0"
    with pytest.raises(UserError, match="schema 'tawm-store/0'.*reads 'tawm-store/1'"):
        Store(tmp_path / "s.zarr")
    with pytest.raises(UserError, match="not a tawm store"):
        Store(tmp_path / "missing.zarr")


def _copy(src, dst):
    import shutil

    shutil.copytree(src, dst)
    return dst


def test_rows_past_the_last_visible_end_are_invisible_and_truncated(tmp_path, tiny_store):
    path = _copy(tiny_store, tmp_path / "s.zarr")
    store = Store(path, mode="a")
    n_rows, n_ep = store.n_rows, store.n_episodes
    # An interrupted append: rows and a meta entry written, the end not yet.
    for key in DATA_KEYS:
        arr = store.root[f"data/{key}"]
        arr.resize((n_rows + 50, *arr.shape[1:]))
    store.root["meta/seed"].resize((n_ep + 1,))
    # ... and an interrupted resize of episode_ends (fill value 0, chunk never written).
    store.root["meta/episode_ends"].resize((n_ep + 1,))
    reopened = Store(path, mode="a")
    assert reopened.n_episodes == n_ep and reopened.n_rows == n_rows
    reopened.truncate_to_visible()
    assert Store(path).root["data/frame"].shape[0] == n_rows


def test_check_rows_names_broken_invariants(tiny_store):
    store = Store(tiny_store)
    rows = store.load()
    rows["action"] = rows["action"].copy()
    rows["action"][5] = np.nan
    rows["hold"] = rows["hold"].copy()
    rows["hold"][store.episode_ends[0] - 1] = 3
    problems = check_rows(store, rows)
    assert any("NaN exactly on episodes' last rows" in p for p in problems)
    assert any("data/hold must be -1" in p for p in problems)


def test_manifest_detects_changed_values_and_flipped_chunk_bytes(tmp_path, tiny_store):
    path = _copy(tiny_store, tmp_path / "s.zarr")
    store = Store(path, mode="a")
    store.root["data/time"][3] = 1.0  # a changed value: invariants and manifest both see it
    problems = verify(Store(path))
    assert any("data/time" in p and "sha256" in p for p in problems)

    path2 = _copy(tiny_store, tmp_path / "t.zarr")
    chunk = next(p for p in (path2 / "data" / "frame" / "c").rglob("*") if p.is_file())
    raw = bytearray(chunk.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    chunk.write_bytes(bytes(raw))
    assert verify(Store(path2)), "a flipped byte in a chunk must be reported"


def test_manifest_missing_means_unfinished(tmp_path, tiny_store):
    path = _copy(tiny_store, tmp_path / "s.zarr")
    meta = json.loads((path / "zarr.json").read_text())
    del meta["attributes"]["manifest"]
    (path / "zarr.json").write_text(json.dumps(meta))
    assert any("no sha256 manifest" in p for p in verify(Store(path)))
