"""Minari datasets from a store: one per Δt (Minari assumes one rate), episodes cut into chains.

Written with Minari's ``create_dataset_from_buffers``; the env spec is ``tawm/<task>`` at the Δt
and the store's h, so ``recover_environment()`` returns the env that produced the data. Each
episode carries its seed and per-observation infos ``success``, ``episode`` and ``row``.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from tawm_data.common.errors import UserError
from tawm_data.common.observation import ACTION_DIM, OBS_DIM
from tawm_data.common.units import format_ms
from tawm_data.exports.layout import describe
from tawm_data.resampling.chains import chain_rows
from tawm_data.resampling.resample import Dataset


def require_minari() -> None:
    """Refuse early, before anything is written, when the minari extra is missing."""
    try:
        import minari  # noqa: F401
    except ImportError:
        raise UserError("--format minari needs Minari: pip install 'tawm[minari]'") from None


def dataset_id(task: str, dt: float) -> str:
    """``mw-lever-pull/dt-10ms-v0``: Minari ids allow no dots, so 2.5 ms is ``2p5ms``."""
    name = task.removesuffix("-v3")
    return f"mw-{name}/dt-{format_ms(dt).replace('.', 'p')}-v0"


@contextmanager
def _datasets_root(path: Path) -> Iterator[None]:
    # Minari finds its datasets folder only through this variable; restore the caller's value.
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _episodes(ds: Dataset, k: int, starts: np.ndarray, lengths: np.ndarray) -> Iterator[Any]:
    from minari.data_collector import EpisodeBuffer

    seeds = ds.store.meta("seed")
    for i, (start, steps) in enumerate(zip(starts, lengths, strict=True)):
        rows = chain_rows(int(start), int(steps), k)
        truncated = np.zeros(steps, dtype=bool)
        truncated[-1] = True
        episode = int(ds.episode_of_row[start])
        from_reset = start == ds.starts[episode]
        yield EpisodeBuffer(
            id=i,
            # A chain from the reset replays from the recorded seed: env.reset(seed=...) rebuilds its layout.
            seed=int(seeds[episode]) if from_reset else None,
            observations=ds.obs_at(rows, k).astype(np.float32),
            actions=ds.action[rows[:-1]],
            rewards=ds.reward[rows[1:]],
            terminations=np.zeros(steps, dtype=bool),
            truncations=truncated,
            infos={"success": ds.success[rows], "episode": np.full(len(rows), episode, dtype=np.int64),
                   "row": rows},
        )


def env_spec(ds: Dataset, dt: float) -> Any:
    """The ``tawm/<task>`` env's spec at this store's h and at Δt, episodes as long as its longest;
    ``max_episode_steps`` is their length in steps of Δt (d3rlpy's ``get_minari`` needs it)."""
    from dataclasses import replace

    import gymnasium as gym

    from tawm_data.envs import env_id
    from tawm_data.envs.ours import episode_steps

    duration = float((ds.ends - ds.starts - 1).max()) * ds.physics_dt
    spec = gym.spec(env_id(ds.task))
    return replace(spec, max_episode_steps=episode_steps(duration, dt),
                   kwargs={**spec.kwargs, "dt": dt, "physics_dt": ds.physics_dt, "duration": duration})


def write_minari(ds: Dataset, ks: list[int], root: Path, min_steps: int, prov: dict[str, Any],
                 shape: str = "chains") -> str:
    """One Minari dataset per k under the datasets folder ``root``; returns a summary line."""
    import gymnasium as gym
    import minari

    from tawm_data.exports.hdf5 import selected_chains

    obs_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)
    act_space = gym.spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)
    root.mkdir(parents=True)
    root = root.resolve()  # Minari joins a relative datasets folder onto itself when it sizes a dataset
    written = []
    with _datasets_root(root), warnings.catch_warnings():
        # Minari warns that author and code permalink are unset: the provenance it asks for is in
        # the metadata's "tawm" entry.
        warnings.filterwarnings("ignore", category=UserWarning, module=r"minari\.utils")
        for k in ks:
            dt = k * ds.physics_dt
            ident = dataset_id(ds.task, dt)
            dataset = minari.create_dataset_from_buffers(
                dataset_id=ident, buffer=_episodes(ds, k, *selected_chains(ds, k, shape, min_steps)),
                env=env_spec(ds, dt),
                observation_space=obs_space, action_space=act_space, algorithm_name=_policy_mix(ds),
                description=(f"Meta-World {ds.task} at control period {format_ms(dt)}, exact transitions "
                             f"of a tawm store recorded at h = {format_ms(ds.physics_dt)}; episodes are "
                             f"{describe(shape, 'minari')['episode_cut']}."),
            )
            dataset.storage.update_metadata({"dt": dt, "physics_dt": ds.physics_dt, **describe(shape, "minari"),
                                             "tawm": prov})
            written.append(f"{ident} ({dataset.total_episodes} episodes, {dataset.total_steps} steps)")
    first = dataset_id(ds.task, ks[0] * ds.physics_dt)
    return ("minari datasets: " + "; ".join(written) + f"; open one with MINARI_DATASETS_PATH={root} and "
            f"minari.load_dataset('{first}'), or minari.MinariDataset('{root / first / 'data'}')")


def _policy_mix(ds: Dataset) -> str:
    kinds, counts = np.unique(np.array([str(p) for p in ds.policy]), return_counts=True)
    return "tawm behaviour mix: " + ", ".join(f"{k} {c}" for k, c in zip(kinds, counts, strict=True))


def d3rlpy_dataset(episodes: list[Any]) -> Any:
    """A d3rlpy MDPDataset of Minari episodes keeping all L transitions of each: its L+1
    observations, the last with a zero placeholder action and a timeout (d3rlpy's get_minari
    pairs L+1 observations with L actions and drops one transition per episode)."""
    import d3rlpy

    return d3rlpy.dataset.MDPDataset(
        np.concatenate([e.observations for e in episodes]),
        np.concatenate([np.vstack([e.actions, np.zeros((1, ACTION_DIM), np.float32)]) for e in episodes]),
        np.concatenate([np.append(e.rewards, 0.0) for e in episodes]),
        np.zeros(sum(len(e.observations) for e in episodes)),
        np.concatenate([np.append(np.zeros(len(e.actions)), 1.0) for e in episodes]),
        action_space=d3rlpy.ActionSpace.CONTINUOUS, action_size=ACTION_DIM)
