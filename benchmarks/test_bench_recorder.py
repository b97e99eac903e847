"""Recorder throughput vs raw ``mj_step`` and Meta-World's own loop, measured in one run.

Run: ``bash scripts/bench.sh benchmarks/test_bench_recorder.py``. Goals: recorder rows/s >= 0.5x
raw ``mj_step`` steps/s per core (about 10x Meta-World's ``env.step`` at frame_skip 1);
with the reward/success labels >= 0.35x. Tasks with a vectorised reward twin
(tawm_data.recording.batch_labels: the paper's nine) label an episode at once; the others (reach here) call Meta-World's
``evaluate_state`` per row. Both labelled rates are reported, so the report shows what the twin gives.
Asserted (ratios of one run): labelled rows/s >= 0.03x the same episodes' physics in C (README's
table: 0.11-0.68x; beside the study, 2026-12-22: 0.18-0.37x), and with a twin >= 1.2x the per-row
path (README: 3-7x; beside the study: 2.0-2.5x).
"""

import time
import warnings

import mujoco
import mujoco.rollout
import numpy as np
import pytest

from benchmarks.report import python_profile_table
from tawm_data.collect import CollectConfig
from tawm_data.recording.batch_labels import BATCH_LABELS
from tawm_data.recording.frames import frame_spec
from tawm_data.recording.physics import STATE_SPEC
from tawm_data.recording.recorder import Recorder
from tawm_data.recording.tasks import make_env, reset_to_layout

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
@pytest.mark.parametrize("task", ["assembly-v3", "sweep-into-v3", "lever-pull-v3", "handle-pull-v3", "faucet-open-v3",
                                  "basketball-v3", "hammer-v3", "pick-out-of-hole-v3", "box-close-v3", "reach-v3"])
@pytest.mark.parametrize("behaviour", ["random", "expert"])
@pytest.mark.parametrize("schedule", [CollectConfig.schedule, "mixed"])
def test_recorder_rows_per_second_vs_raw_mj_step(benchmark, task, behaviour, schedule):
    env = make_env(task)
    rec = Recorder(task, H, env, frame_spec(env))
    ep = rec.record(0, behaviour, DURATION, schedule, 0.05, label=False)
    layout = ep.rand_vec
    n = ep.n_rows - 1
    reset_to_layout(env, layout, H)
    raw = _rate(lambda: _raw_mj_step(env, n), n)
    reset_to_layout(env, layout, H)
    mw = _rate(lambda: _metaworld_loop(env, 5000), 5000)
    # The same episodes with and without labels: an episode's cost depends on its behaviour's path.
    seeds = list(range(1, 4))
    order = iter(seeds)
    result = benchmark.pedantic(lambda: rec.record(next(order), behaviour, DURATION, schedule, 0.05, label=False),
                                rounds=len(seeds), iterations=1)
    loop = result.n_rows / benchmark.stats.stats.mean
    episodes = []
    labelled = _rate(lambda: episodes.extend(rec.record(s, behaviour, DURATION, schedule, 0.05) for s in seeds),
                     result.n_rows * len(seeds))
    physics = sum(ep.n_rows - 1 for ep in episodes) / sum(_rollout(env, ep) for ep in episodes)
    per_row = _rate(lambda: _record_labelled_per_row(rec, seeds[0], behaviour, schedule), result.n_rows)
    twin = task in BATCH_LABELS
    benchmark.extra_info.update(raw_mj_step=raw, metaworld_env_step=mw, recorder_rows=loop, recorder_labelled_rows=labelled,
                                recorder_labelled_rows_per_row_path=per_row, vectorised_labels=twin,
                                ratio_vs_raw=loop / raw, ratio_vs_metaworld=loop / mw, labelled_ratio_vs_raw=labelled / raw,
                                labelled_per_row_ratio_vs_raw=per_row / raw, episode_physics_in_c=physics,
                                labelled_ratio_vs_episode_physics=labelled / physics)
    print(f"\n[{task} {behaviour} {schedule}] raw mj_step {raw:,.0f}/s | Meta-World env.step (frame_skip 1) {mw:,.0f}/s | "
          f"recorder {loop:,.0f} rows/s = {loop / raw:.2f}x raw, {loop / mw:.1f}x Meta-World | "
          f"with labels ({'vectorised twin' if twin else 'per-row evaluate_state'}) {labelled:,.0f} rows/s = "
          f"{labelled / raw:.2f}x raw (goal 0.35x), {labelled / physics:.2f}x the same episodes' physics in C "
          f"({physics:,.0f} steps/s, mujoco.rollout); per-row evaluate_state {per_row:,.0f} rows/s = {per_row / raw:.2f}x")
    if labelled / raw < 0.35:
        print("labelled recording is below 0.35x raw mj_step; where a 1.25 s episode's time goes (cProfile):")
        print(python_profile_table(lambda: rec.record(98, behaviour, 1.25, schedule, 0.05)))
    assert labelled / physics >= 0.03, f"labelled recording {labelled / physics:.2f}x its own physics"
    assert not twin or labelled >= 1.2 * per_row, f"vectorised labels {labelled / per_row:.2f}x the per-row path"


def _record_labelled_per_row(rec, seed, behaviour, schedule):
    """A labelled recording by Meta-World's own evaluate_state at every row (the path before the vectorised twins)."""
    ep = rec.record(seed, behaviour, DURATION, schedule, 0.05, label=False)
    return rec.label_each_row(ep.sim_state, ep.frame.astype(np.float64), ep.action, ep.goal)  # timing only


def _rollout(env, ep):
    """Step ``ep``'s own physics in C (``mujoco.rollout``, its inputs read from the stored rows): the
    baseline that includes the contacts the behaviour makes, which an idle arm's ``mj_step`` does not.
    Returns the seconds the rollout alone took."""
    m, states = env.model, ep.sim_state
    d = mujoco.MjData(m)
    inputs = int(mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT)
    control = np.empty((len(states) - 1, mujoco.mj_stateSize(m, inputs)))
    for t in range(len(control)):  # row t + 1 holds the inputs step t ran under
        mujoco.mj_setState(m, d, states[t + 1], STATE_SPEC)
        mujoco.mj_getState(m, d, control[t], inputs)
    mujoco.mj_setState(m, d, states[0], STATE_SPEC)
    full = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    start = np.empty(mujoco.mj_stateSize(m, full))
    mujoco.mj_getState(m, d, start, full)
    t0 = time.perf_counter()
    mujoco.rollout.rollout(m, d, start, control[None], control_spec=inputs, initial_warmstart=d.qacc_warmstart[None].copy())
    return time.perf_counter() - t0
