"""Data-path benchmarks: sampler throughput, and load time and memory of a 1 M-row store.

Run: .venv/bin/pytest benchmarks/test_bench_data.py -m benchmark --benchmark-enable -p no:cacheprovider -s

The store is ``$TAWM_BENCH_STORE`` if set (e.g. recorded once with ``python -m tawm_data.collect
--task lever-pull-v3 --episodes 80 --out /tmp/tawm_bench/lever-pull-1m.zarr --workers 2``: 80 x 12 501
rows), else that store is recorded into a temporary folder first (minutes).

Throughput is reported against a baseline measured in the same run on the same arrays: a plain
NumPy fancy-index gather of the same output (2 x 256 observations of 39 floats, actions, rewards,
success, dt) from uniformly random rows, with none of the sampler's work (Δt draw, snapping to
available k, finding exact starts, episode clamping, tensors). Goal: 1 M exact transitions/s.
Asserted (a ratio of one run, with a margin for a busy 2-core machine): the sampler's rate >=
MIN_X_GATHER x the gather's (beside the study, 2026-12-22: 0.65-0.81x on 1 M rows, the sampler at
0.78-1.10 M/s; 0.79-0.83x on 150 k rows).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
import timeit
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from tawm_data.resampling.resample import Dataset
from tawm_data.resampling.sampling import DtSampler, SequenceSampler
from tawm_data.storage.store import DATA_KEYS, META_KEYS, Store

pytestmark = pytest.mark.benchmark
BATCH = 256
GOAL_PER_S = 1_000_000  # exact transitions per second (the data path's goal), reported only
MIN_X_GATHER = 0.4
"""The sampler's rate as a fraction of the plain gather's that is asserted."""


@pytest.fixture(scope="module")
def store_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    given = os.environ.get("TAWM_BENCH_STORE")
    if given:
        return Path(given)
    out = tmp_path_factory.mktemp("bench") / "lever-pull-1m.zarr"
    subprocess.run([sys.executable, "-m", "tawm_data.collect", "--task", "lever-pull-v3", "--episodes", "80",
                    "--out", str(out), "--workers", "2"], check=True)
    return out


@pytest.fixture(scope="module")
def ds(store_path: Path) -> Dataset:
    return Dataset.load(store_path)


def uncompressed_bytes(store: Store) -> dict[str, int]:
    """Bytes of every visible array in RAM, and of the ones Dataset.load keeps."""
    sizes = {f"data/{k}": store.root[f"data/{k}"][:1].nbytes * store.n_rows for k in DATA_KEYS}
    sizes |= {f"meta/{k}": store.meta(k).nbytes for k in META_KEYS if store.meta(k).dtype.kind != "T"}
    loaded = sum(sizes[f"data/{k}"] for k in ("frame", "action", "hold", "reward", "success"))
    return {"store": sum(sizes.values()), "loaded_keys": loaded}


def _baseline(ds: Dataset, rng: np.random.Generator):
    n = len(ds.frame)

    def gather() -> tuple:
        rows = rng.integers(n - 101, size=BATCH)
        nxt = rows + 20
        obs = np.stack([np.concatenate([ds.frame[r], ds.frame[r - 1], ds.goal[ds.episode_of_row[r]]], axis=-1)
                        for r in (rows, nxt)])
        return obs, ds.action[rows], ds.reward[nxt], ds.success[nxt], np.full(BATCH, 0.01, np.float32)

    return gather


def _best_per_call(fn, number: int = 200, repeat: int = 7) -> float:
    # The minimum over repeats is the least disturbed by other processes on shared CPUs.
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


def test_transitions_per_second(benchmark, ds: Dataset) -> None:
    sampler = SequenceSampler(ds, None, horizon=1, dt=DtSampler.loguniform(0.0005, 0.05), batch_size=BATCH, seed=0)
    batch = benchmark(sampler.sample)
    k = np.rint(batch.dt.numpy() / ds.physics_dt).astype(np.int64)
    assert batch.obs.shape == (2, BATCH, 39) and len(np.unique(k)) > 5  # a real mixture of Δt
    assert np.all(ds.rem[batch.start] >= k)  # every sample is an exact transition
    sampler_s = _best_per_call(sampler.sample)
    baseline_s = _best_per_call(_baseline(ds, np.random.default_rng(0)))
    rate, base_rate = BATCH / sampler_s, BATCH / baseline_s
    benchmark.extra_info.update({"transitions_per_s": rate, "baseline_gather_per_s": base_rate,
                                 "ratio_to_baseline": rate / base_rate, "rows": len(ds.frame)})
    index_mib = (sampler.flat.nbytes + sampler.offsets.nbytes) / 2**20
    print(f"\nsampler: {rate / 1e6:.2f} M exact transitions/s in batches of {BATCH}, Δt log-uniform "
          f"[0.5 ms, 50 ms] ({'meets' if rate >= GOAL_PER_S else 'below'} the goal of {GOAL_PER_S / 1e6:g} M/s); "
          f"plain numpy gather: {base_rate / 1e6:.2f} M/s; ratio {rate / base_rate:.2f}; start index {index_mib:.0f} MiB")
    assert rate >= MIN_X_GATHER * base_rate, f"sampler {rate / base_rate:.2f}x the plain gather (>= {MIN_X_GATHER})"


def test_load_time(benchmark, store_path: Path) -> None:
    ds = benchmark.pedantic(Dataset.load, args=(store_path,), rounds=3, iterations=1)
    store = Store(store_path)
    sizes = uncompressed_bytes(store)
    on_disk = sum(f.stat().st_size for f in store_path.rglob("*") if f.is_file())
    best = benchmark.stats.stats.min
    benchmark.extra_info.update({"rows": store.n_rows, "load_s": best, "store_uncompressed_bytes": sizes["store"],
                                 "on_disk_bytes": on_disk})
    print(f"\nload: {store.n_rows:,} rows in {best:.2f} s (best of 3); store {sizes['store'] / 2**20:.0f} MiB "
          f"uncompressed, {on_disk / 2**20:.0f} MiB on disk ({sizes['store'] / max(best, 1e-9) / 2**20:.0f} MiB/s)")
    assert len(ds.frame) == store.n_rows >= 1_000_000


def test_load_memory(store_path: Path) -> None:
    sizes = uncompressed_bytes(Store(store_path))
    tracemalloc.start()
    start = time.perf_counter()
    ds = Dataset.load(store_path)
    wall = time.perf_counter() - start
    held, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f"\nload memory: peak {peak / 2**20:.0f} MiB, held after load {held / 2**20:.0f} MiB; store "
          f"uncompressed {sizes['store'] / 2**20:.0f} MiB (peak = {peak / sizes['store']:.2f}x), of which "
          f"the loaded keys {sizes['loaded_keys'] / 2**20:.0f} MiB (peak = {peak / sizes['loaded_keys']:.2f}x); "
          f"{wall:.2f} s under tracemalloc")
    rss_mib = _rss_growth_mib(store_path)
    print(f"load RSS: peak resident set grows by {rss_mib:.0f} MiB ({rss_mib * 2**20 / sizes['store']:.2f}x "
          "the uncompressed store), native allocations included")
    assert len(ds.frame) >= 1_000_000
    assert peak <= 2 * sizes["store"], "the data path bounds memory by ~2x the store's uncompressed size"


def _rss_growth_mib(store_path: Path) -> float:
    """Peak RSS growth of Dataset.load in a fresh process (sees what tracemalloc cannot: C buffers).

    Linux: writing 5 to /proc/self/clear_refs resets the peak (VmHWM) to the current RSS, so the
    imports' own peak does not hide the load's.
    """
    code = ("import sys, re; from pathlib import Path; from tawm_data.resampling.resample import Dataset\n"
            "kib = lambda k: int(re.search(k + r':\\s+(\\d+)', Path('/proc/self/status').read_text()).group(1))\n"
            "Path('/proc/self/clear_refs').write_text('5'); before = kib('VmRSS')\n"
            "Dataset.load(sys.argv[1]); print(kib('VmHWM') - before)")
    out = subprocess.run([sys.executable, "-c", code, str(store_path)], capture_output=True, text=True, check=True)
    return int(out.stdout.strip()) / 1024
