"""python -m tawm_data.export: Minari (loaded by minari), D4RL, HDF5 round trip, bad input."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import zarr

from tawm_data import export as exp
from tawm_data.resampling.chains import chains
from tawm_data.resampling.resample import Dataset
from tawm_data.storage.integrity import verify
from tawm_data.storage.store import Layout, Store
from tests.conftest import run_cli as run_cli_in_process


def run_cli(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    return run_cli_in_process(monkeypatch, capsys, exp.main, "tawm_data.export", *args)


def exact_step(hold: np.ndarray, row: int, k: int) -> bool:
    """Independent of the resampler: the k physics steps from ``row`` share one hold."""
    window = hold[row : row + k]
    return len(window) == k and window[0] >= 0 and bool(np.all(window == window[0]))


@pytest.fixture(scope="module")
def ds(tiny_store: Path) -> Dataset:
    return Dataset.load(tiny_store)


def test_minari_loads_with_minari(tiny_store: Path, ds: Dataset, tmp_path: Path, monkeypatch, capsys) -> None:
    minari = pytest.importorskip("minari")
    out = tmp_path / "minari"
    # Minari spends milliseconds per episode: 0.5 ms (one chain per episode) and 1 ms (hundreds
    # of chains cut by the holds) keep this test to a few hundred episodes.
    code, text, err = run_cli(monkeypatch, capsys, tiny_store, "--dt", "1ms", "0.5ms", "--format", "minari", "--out", out)
    assert code == 0, err
    ids = {"mw-lever-pull/dt-0p5ms-v0": 1, "mw-lever-pull/dt-1ms-v0": 2}
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(out))
    assert set(minari.list_local_datasets()) == set(ids)
    hold = Store(tiny_store).data("hold")
    for ident, k in ids.items():
        data = minari.load_dataset(ident)
        assert data.observation_space.shape == (39,) and data.action_space.shape == (4,)
        assert data.total_steps == ds.count(k * ds.physics_dt) and data.storage.metadata["dt"] == k * ds.physics_dt
        starts = []
        for ep in data.iterate_episodes():
            rows = ep.infos["row"]
            assert np.all(np.diff(rows) == k) and all(exact_step(hold, int(r), k) for r in rows[:-1])
            assert rows[0] < k or not exact_step(hold, int(rows[0]) - k, k)  # maximal: nothing before
            assert not exact_step(hold, int(rows[-1]), k)  # maximal: the chain cannot go on
            np.testing.assert_array_equal(ep.observations, ds.obs_at(rows, k))
            np.testing.assert_array_equal(ep.actions, ds.action[rows[:-1]])
            np.testing.assert_array_equal(ep.rewards, ds.reward[rows[1:]])
            assert ep.truncations[-1] and not ep.truncations[:-1].any() and not ep.terminations.any()
            starts.extend(rows[:-1].tolist())
        assert len(starts) == len(set(starts)) == ds.count(k * ds.physics_dt)  # every exact step once
    assert minari.load_dataset("mw-lever-pull/dt-0p5ms-v0").total_episodes == Store(tiny_store).n_episodes
    direct = minari.MinariDataset(out / "mw-lever-pull" / "dt-1ms-v0" / "data")
    assert direct.total_steps == ds.count(0.001)


def test_dataset_ids_have_no_dots() -> None:
    from tawm_data.exports.minari import dataset_id

    assert dataset_id("assembly-v3", 0.0025) == "mw-assembly/dt-2p5ms-v0"
    assert dataset_id("lever-pull-v3", 0.01) == "mw-lever-pull/dt-10ms-v0"


def test_min_steps_drops_only_short_chains(tiny_store: Path, ds: Dataset, tmp_path: Path, monkeypatch, capsys) -> None:
    path, k, m = tmp_path / "long.hdf5", 20, 4
    assert run_cli(monkeypatch, capsys, tiny_store, "--dt", "10ms", "--min-steps", m, "--format", "d4rl", "--out", path)[0] == 0
    with h5py.File(path) as f:
        kept = set(f["infos/row"][:].tolist())
    hold = Store(tiny_store).data("hold")
    for r in np.flatnonzero(ds.rem >= k):  # walk each exact step's chain with the raw holds
        back, ahead = r, r
        while back >= k and exact_step(hold, int(back - k), k):
            back -= k
        while exact_step(hold, int(ahead + k), k):
            ahead += k
        assert (int(r) in kept) == ((ahead - back) // k + 1 >= m), r
    assert kept


def test_d4rl_layout(tiny_store: Path, ds: Dataset, tmp_path: Path, monkeypatch, capsys) -> None:
    path = tmp_path / "lever.hdf5"
    code, _, err = run_cli(monkeypatch, capsys, tiny_store, "--dt", "5ms", "1ms", "--format", "d4rl", "--out", path)
    assert code == 0, err
    with h5py.File(path) as f:
        n = ds.count(0.005) + ds.count(0.001)
        for key, width in (("observations", 39), ("next_observations", 39), ("actions", 4)):
            assert f[key].shape == (n, width) and f[key].dtype == np.float32
        for key in ("rewards", "terminals", "timeouts", "dt", "infos/success"):
            assert f[key].shape == (n,)
        obs, nxt, rows, dt = f["observations"][:], f["next_observations"][:], f["infos/row"][:], f["dt"][:]
        timeouts, k = f["timeouts"][:], np.rint(dt / ds.physics_dt).astype(np.int64)
        assert set(np.round(dt * 1000, 9)) == {1.0, 5.0} and not f["terminals"][:].any()
        np.testing.assert_array_equal(nxt[:-1][~timeouts[:-1]], obs[1:][~timeouts[:-1]])  # chains are contiguous
        np.testing.assert_array_equal(f["rewards"][:], ds.reward[rows + k])
        np.testing.assert_array_equal(f["infos/success"][:], ds.success[rows + k])
        np.testing.assert_array_equal(obs, ds.obs_at(rows, k))
        assert timeouts.sum() == sum(len(chains(ds, kk)[0]) for kk in (2, 10))
        assert "store_fingerprint" in f.attrs["tawm_provenance"]


def test_hdf5_round_trip(tiny_store: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    file, back = tmp_path / "store.hdf5", tmp_path / "back.zarr"
    assert run_cli(monkeypatch, capsys, tiny_store, "--format", "hdf5", "--out", file)[0] == 0
    code, text, err = run_cli(monkeypatch, capsys, "--import-hdf5", file, "--out", back)
    assert code == 0 and "verifies" in text, err
    orig, new = Store(tiny_store), Store(back)
    assert verify(new) == [] and new.attrs == orig.attrs
    for group in ("data", "meta"):
        keys = sorted(orig.root[group].array_keys())
        assert sorted(new.root[group].array_keys()) == keys
        for key in keys:
            a, b = orig.root[f"{group}/{key}"][:], new.root[f"{group}/{key}"][:]
            assert a.dtype == b.dtype and a.shape == b.shape, key
            if a.dtype.kind == "T":  # NumPy's StringDType, zarr's str
                assert a.tolist() == b.tolist(), key
            else:
                assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), key


def _empty_store(tiny_store: Path, path: Path) -> Path:
    src = Store(tiny_store)
    layout = Layout(src.root["data/sim_state"].shape[1], src.root["meta/rand_vec"].shape[1])
    Store.create(path, layout, {k: src.attrs[k] for k in ("task", "physics_dt", "state_spec", "versions")})
    return path


def _tampered_store(tiny_store: Path, path: Path) -> Path:
    shutil.copytree(tiny_store, path)
    zarr.open_group(str(path), mode="r+")["data/reward"][7] = 5.0
    return path


BAD = [
    (["{s}", "--dt", "10ms", "--format", "parquet", "--out", "{o}"], "unknown --format 'parquet'"),
    (["{s}", "--dt", "0ms", "--format", "d4rl", "--out", "{o}"], "not positive"),
    (["{s}", "--dt=-5ms", "--format", "d4rl", "--out", "{o}"], "not positive"),
    (["{s}", "--dt", "2s", "--format", "minari", "--out", "{o}"], "longer than the longest episode"),
    (["{s}", "--dt", "0.75ms", "--format", "d4rl", "--out", "{o}"], "not a whole multiple"),
    (["{s}", "--dt", "60ms", "--format", "d4rl", "--out", "{o}"], "no exact transitions at Δt = 60ms"),  # holds <= 50 ms
    (["{s}", "--format", "d4rl", "--out", "{o}"], "give --dt"),
    (["{s}", "--dt", "10", "--format", "d4rl", "--out", "{o}"], "needs a unit"),
    (["{s}", "--dt", "10ms", "--format", "minari", "--shape", "transitions", "--out", "{o}"],
     "is not one for --format minari"),
    (["{s}", "--dt", "20ms", "--format", "d4rl", "--shape", "episodes", "--out", "{o}"],
     "record with --schedule fixed --max-hold 20ms"),
    (["{s}", "--dt", "10ms", "--format", "hdf5", "--out", "{o}"], "drop --dt"),
    (["{empty}", "--dt", "10ms", "--format", "d4rl", "--out", "{o}"], "is empty"),
    (["{tampered}", "--dt", "10ms", "--format", "d4rl", "--out", "{o}"], "fails verification"),
    (["{s}", "--dt", "10ms", "--format", "d4rl", "--out", "{exists}"], "exists: remove it"),
    (["--import-hdf5", "{s}/zarr.json", "--out", "{o}"], "not an HDF5 file"),
    (["--import-hdf5", "{h5}", "--out", "{o}"], "not a tawm store export"),
]


@pytest.mark.parametrize("args, words", BAD, ids=[w for _, w in BAD])
def test_bad_input_one_line_nothing_written(args, words, tiny_store: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    work = tmp_path / "work"
    work.mkdir()
    paths = {"s": tiny_store, "o": work / "out" / "x.hdf5", "exists": work / "here.hdf5",
             "empty": _empty_store(tiny_store, tmp_path / "empty.zarr"),
             "tampered": _tampered_store(tiny_store, tmp_path / "tampered.zarr")}
    paths["exists"].write_bytes(b"keep")
    paths["h5"] = tmp_path / "other.hdf5"
    h5py.File(paths["h5"], "w").close()  # an HDF5 file that no tawm export wrote
    before = sorted(work.rglob("*"))
    code, out, err = run_cli(monkeypatch, capsys, *[a.format(**paths) for a in args])
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert words in err, err
    assert sorted(work.rglob("*")) == before and paths["exists"].read_bytes() == b"keep"


def test_missing_minari_extra(monkeypatch) -> None:
    from tawm_data.exports.minari import require_minari

    monkeypatch.setitem(sys.modules, "minari", None)  # makes `import minari` raise ImportError
    with pytest.raises(exp.UserError, match=r"pip install 'tawm\[minari\]'"):
        require_minari()


def test_failed_write_leaves_nothing(tiny_store: Path, tmp_path: Path, monkeypatch) -> None:
    import tawm_data.exports.hdf5 as eh

    def boom(*args, **kwargs):
        Path(args[2]).write_bytes(b"half")  # a partial file, as an interrupted write leaves
        raise OSError("disk full")

    monkeypatch.setattr(eh, "write_d4rl", boom)
    out = tmp_path / "x.hdf5"
    with pytest.raises(OSError):
        exp.export(exp.ExportConfig(store=tiny_store, dt=[0.01], format="d4rl", out=out))
    assert list(tmp_path.iterdir()) == []


def test_module_entry_point(tiny_store: Path, tmp_path: Path) -> None:
    out = tmp_path / "t.hdf5"
    proc = subprocess.run([sys.executable, "-m", "tawm_data.export", str(tiny_store), "--dt", "10ms",
                           "--format", "d4rl", "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file() and "transitions at 10ms" in proc.stdout
