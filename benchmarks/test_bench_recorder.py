"""Recorder throughput vs raw ``mj_step`` and Meta-World's own loop, measured in one run.

Run: ``bash scripts/bench.sh benchmarks/test_bench_recorder.py``. Goals: recorder rows/s >= 0.5x
raw ``mj_step`` steps/s per core (issue 2; about 10x Meta-World's ``env.step`` at frame_skip 1);
with the reward/success labels >= 0.35x (issue 17). The labelled rate is also measured with
Meta-World's own ``touching_object`` (``make_env`` replaces it by an array-based twin, tested equal
in tests/tawm_data/test_tasks.py), so the report shows what that replacement gives.
"""

import time
import warnings

import mujoco
import numpy as np
import pytest

from benchmarks.report import python_profile_table
from tawm_data.frames import frame_spec
from tawm_data.recorder import Recorder
from tawm_data.tasks import make_env, reset_to_layout

H, DURATION = 0.0005, 6.25


def _rate(fn, n):
    t0 = time.perf_counter()
    fn()
    return n / (time.perf_counter() - t0)


def _raw_mj_step(env, n):
    m, d = env.model, env.data
    for _ in range(n):
        mujoco.mj_step(m, d)


def _metaworld_loop(env, n):
    env.frame_skip = 1
    rng = np.random.default_rng(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(n):
            env.curr_path_length = 0  # Meta-World refuses steps past 500
            env.step(rng.uniform(-1, 1, 4).astype(np.float32))


@pytest.mark.benchmark
@pytest.mark.parametrize("task", ["assembly-v3", "sweep-into-v3"])
@pytest.mark.parametrize("behaviour", ["random", "expert"])
def test_recorder_rows_per_second_vs_raw_mj_step(benchmark, task, behaviour):
    env = make_env(task)
    rec = Recorder(task, H, env, frame_spec(env))
    ep = rec.record(0, behaviour, DURATION, "mixed", 0.05, label=False)
    layout = ep.rand_vec
    n = ep.n_rows - 1
    reset_to_layout(env, layout, H)
    raw = _rate(lambda: _raw_mj_step(env, n), n)
    reset_to_layout(env, layout, H)
    mw = _rate(lambda: _metaworld_loop(env, 5000), 5000)
    seeds = iter(range(1, 1000))
    result = benchmark.pedantic(lambda: rec.record(next(seeds), behaviour, DURATION, "mixed", 0.05, label=False),
                                rounds=5, iterations=1)
    loop = result.n_rows / benchmark.stats.stats.mean
    labelled = _rate(lambda: rec.record(99, behaviour, DURATION, "mixed", 0.05), result.n_rows)
    patched = env.__dict__.pop("touching_object", None)
    metaworlds = _rate(lambda: rec.record(99, behaviour, DURATION, "mixed", 0.05), result.n_rows)
    if patched is not None:
        env.touching_object = patched
    benchmark.extra_info.update(raw_mj_step=raw, metaworld_env_step=mw, recorder_rows=loop, recorder_labelled_rows=labelled,
                                ratio_vs_raw=loop / raw, ratio_vs_metaworld=loop / mw, labelled_ratio_vs_raw=labelled / raw)
    print(f"\n[{task} {behaviour}] raw mj_step {raw:,.0f}/s | Meta-World env.step (frame_skip 1) {mw:,.0f}/s | "
          f"recorder {loop:,.0f} rows/s = {loop / raw:.2f}x raw, {loop / mw:.1f}x Meta-World | "
          f"with labels {labelled:,.0f} rows/s = {labelled / raw:.2f}x raw (goal 0.35x; with Meta-World's own "
          f"touching_object {metaworlds:,.0f} rows/s = {metaworlds / raw:.2f}x)")
    if labelled / raw < 0.35:
        print("labelled recording is below 0.35x raw mj_step; where a 1.25 s episode's time goes (cProfile):")
        print(python_profile_table(lambda: rec.record(98, behaviour, 1.25, "mixed", 0.05)))
