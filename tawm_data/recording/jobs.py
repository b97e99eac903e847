"""Episodes as independent jobs: planned from the seed, run in any executor, written in order.

Each episode's bytes depend only on (task, seed, episode index), never on which worker ran it
or when, so a resumed run equals an uninterrupted one. One writer (this process) appends
episodes in index order; a kill at any moment leaves only invisible garbage (see ``store``).
"""

from __future__ import annotations

import math
from collections import defaultdict
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from tqdm import tqdm

from tawm_data.common import provenance
from tawm_data.common.executors import executor
from tawm_data.recording.physics import STATE_SPEC
from tawm_data.storage.integrity import seal
from tawm_data.storage.store import Layout, Store


@dataclass(frozen=True)
class EpisodeJob:
    task: str
    index: int
    seed: int
    behaviour: str


def episode_seed(seed: int, task: str, index: int) -> int:
    """A 63-bit seed for one episode, independent across tasks and indices."""
    key = [seed, index, *task.encode()]
    return int(np.random.SeedSequence(key).generate_state(1, np.uint64)[0] >> np.uint64(1))


def assign_behaviours(n: int, fractions: dict[str, float], seed: int) -> list[str]:
    """Episode behaviours in the given fractions (largest remainder), in a seeded order."""
    exact = {k: v * n for k, v in fractions.items()}
    counts = {k: math.floor(v) for k, v in exact.items()}
    for k in sorted(exact, key=lambda k: counts[k] - exact[k])[: n - sum(counts.values())]:
        counts[k] += 1
    kinds = [k for k in sorted(counts) for _ in range(counts[k])]
    order = np.random.default_rng(seed).permutation(n)
    return [kinds[i] for i in order]


def plan_jobs(tasks: list[str], episodes: int, seed: int, fractions: dict[str, float]) -> list[EpisodeJob]:
    jobs = []
    for task in tasks:
        for i, kind in enumerate(assign_behaviours(episodes, fractions, seed)):
            jobs.append(EpisodeJob(task, i, episode_seed(seed, task, i), kind))
    return jobs


_RECORDERS: dict[tuple[str, float], Any] = {}


def recorder_for(task: str, physics_dt: float) -> Any:
    """This process's recorder for (task, h), built once (env, frame spec)."""
    from tawm_data.recording.frames import frame_spec
    from tawm_data.recording.recorder import Recorder
    from tawm_data.recording.tasks import make_env

    key = (task, physics_dt)
    if key not in _RECORDERS:
        env = make_env(task)
        _RECORDERS[key] = Recorder(task, physics_dt, env, frame_spec(env))
    return _RECORDERS[key]


def run_episode(job: EpisodeJob, cfg: Any) -> Any:
    """Record one job's episode (runs in a worker)."""
    rec = recorder_for(job.task, cfg.physics_dt)
    ep = rec.record(job.seed, job.behaviour, cfg.episode_length, cfg.schedule, cfg.max_hold, period=cfg.period())
    if cfg.stop_on_success and ep.success:
        ep = rec.truncate_at_success(ep)
    ep.index = job.index
    return ep


def _open_or_create(task: str, path: Path, cfg: Any) -> Store:
    if path.exists():
        store = Store(path, mode="a")
        store.truncate_to_visible()
        return store
    rec = recorder_for(task, cfg.physics_dt)
    env = rec.env
    from tawm_data.recording.policies import medium_recipe

    attrs = {
        "task": task,
        "physics_dt": cfg.physics_dt,
        "state_spec": STATE_SPEC,
        "versions": provenance.versions(("tawm", "metaworld", "mujoco", "numpy")),
        "git_commit": provenance.git_commit(),
        "config": cfg.identity(),
        "frame_source": "index-gather" if rec.spec else "metaworld-per-row",
        "medium_recipe": medium_recipe(task).__dict__,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    layout = Layout(state_size=mujoco.mj_stateSize(env.model, STATE_SPEC), rand_vec_size=len(env._random_reset_space.low))
    return Store.create(path, layout, attrs)


def run_jobs(cfg: Any, paths: dict[str, Path], jobs: list[EpisodeJob], workers: int) -> dict:
    with executor(cfg.scheduler, workers) as pool:  # first: an unreachable scheduler leaves no store
        return _run_jobs(pool, cfg, paths, jobs, workers)


def _run_jobs(pool: Any, cfg: Any, paths: dict[str, Path], jobs: list[EpisodeJob], workers: int) -> dict:
    stores = {t: _open_or_create(t, p, cfg) for t, p in paths.items()}
    done = {t: _done_indices(s) for t, s in stores.items()}
    todo = [j for j in jobs if j.index > done[j.task]]
    report = {"episodes": 0, "skipped": len(jobs) - len(todo), "rows": 0, "discarded": [],
              "success_by_kind": defaultdict(lambda: [0, 0])}
    with tqdm(total=len(todo), unit="ep", desc="collect") as bar:
        pending: dict[tuple[str, int], Future] = {}
        queue = list(todo)
        next_index = {t: done[t] + 1 for t in stores}
        limit = max(2 * workers, 2)
        while queue or pending:
            while queue and len(pending) < limit:
                job = queue.pop(0)
                pending[(job.task, job.index)] = pool.submit(run_episode, job, cfg)
            # Write strictly in index order per task, so the store never depends on timing.
            for task in stores:
                key = (task, next_index[task])
                if key in pending:
                    ep = pending.pop(key).result()
                    _write(stores[task], ep, report)
                    next_index[task] += 1
                    bar.update(1)
                    bar.set_postfix(rows_per_s=f"{report['rows'] / max(bar.format_dict['elapsed'], 1e-9):,.0f}")
    for store in stores.values():
        seal(store)
    report["success_by_kind"] = dict(report["success_by_kind"])
    return report


def _done_indices(store: Store) -> int:
    """The last episode index written; later indices are (re)run (a discarded one is again)."""
    written = store.meta("episode_index")
    return int(written.max()) if len(written) else -1


def _write(store: Store, ep: Any, report: dict) -> None:
    if ep.discarded:
        report["discarded"].append(f"{store.task} episode {ep.index}: {ep.discarded}")
    else:
        store.append(ep)
        report["rows"] += ep.n_rows
        stats = report["success_by_kind"][ep.behaviour]
        stats[0] += int(ep.success)
        stats[1] += 1
    report["episodes"] += 1
