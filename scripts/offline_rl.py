"""Print the figures of docs/offline-rl.md: what d3rlpy, Minari and stable-baselines3 users get.

Per task: record a fixed-rate 25 ms store (``collect --schedule fixed --max-hold 25ms``), score the
scripted expert at 25 ms in ``tawm/<task>``, train d3rlpy's BC on the store's whole episodes at
25 ms (``export --format d4rl --shape episodes``) and score it on the same seeds, load the Minari
export with ``d3rlpy.datasets.get_minari`` and with docs/offline-rl.md's loader and count the
transitions each keeps, then run stable-baselines3's PPO on ``tawm/<task>`` at each ``--ppo-dt``.
``--contrast`` also trains BC on a store of the default schedule and behaviour mix, exported as chains
at 25 ms (what a new user tries first).
Needs the d3rlpy, minari and sb3 extras: ``pip install -e '.[d3rlpy,minari,sb3]'``.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tyro

from tawm_data.common.units import SecondsList
from tawm_data.exports.minari import d3rlpy_dataset


@dataclass
class OfflineRLConfig:
    """Record, export, train and score what an offline-RL user would, and print the figures."""

    task: list[str] = field(default_factory=lambda: ["drawer-close-v3", "button-press-topdown-v3"])
    """Meta-World v3 tasks to measure."""
    episodes: int = 12
    """Expert episodes recorded per task (the store BC learns from)."""
    episode_length: float = 6.25
    """Seconds per recorded and scored episode (collect's default)."""
    dt: float = 0.025
    """Control period (s) of the fixed-rate store, BC and the scores."""
    bc_steps: int = 3000
    """d3rlpy BC gradient steps."""
    eval_episodes: int = 10
    """Episodes scored per policy, on the closed loop's evaluation seed 2 layouts."""
    ppo_dt: SecondsList = field(default_factory=lambda: [0.01, 0.025, 0.05])
    """Control periods at which PPO runs, with units."""
    ppo_steps: int = 2048
    """PPO environment steps per control period (one rollout of SB3's default n_steps)."""
    contrast: bool = True
    """Also score BC trained on the default-schedule store's 25 ms chains (same episodes and steps)."""
    seed: int = 0
    """Seed of the store, BC and PPO."""
    out: Path | None = None
    """Keep the stores and exports here (default: a temporary folder)."""


def score(env, act, seeds: list[int]) -> int:
    """Episodes (one per seed) in which ``act(obs)`` reaches success at any step (Meta-World's rule)."""
    wins = 0
    for s in seeds:
        obs, _ = env.reset(seed=s)
        while True:
            obs, _, terminated, truncated, info = env.step(act(obs))
            if info["success"]:
                wins += 1
                break
            if terminated or truncated:
                break
    return wins


def minari_counts(out: Path, ident: str) -> dict[str, int]:
    """Transitions in the Minari export, in get_minari's dataset, and in docs/offline-rl.md's loader."""
    import d3rlpy
    import minari

    os.environ["MINARI_DATASETS_PATH"] = str(out)
    ds = minari.load_dataset(ident)
    got, _ = d3rlpy.datasets.get_minari(ident)
    eps = list(ds)
    mine = d3rlpy_dataset(eps)
    aligned = sum(np.array_equal(a.observations, e.observations[:-1]) for a, e in zip(got.episodes, eps, strict=True))
    return {"export": ds.total_steps, "episodes": ds.total_episodes, "get_minari": got.transition_count,
            "get_minari_aligned_episodes": int(aligned), "recipe": mine.transition_count}


def measure_task(cfg: OfflineRLConfig, task: str, root: Path) -> dict:
    from tawm_data.collect import CollectConfig, collect
    from tawm_data.envs.ours import TawmEnv
    from tawm_data.export import ExportConfig, export
    from tawm_data.recording.jobs import episode_seed
    from tawm_data.recording.policies import Expert

    store = root / f"{task}.zarr"
    if not store.exists():
        collect(CollectConfig(task=[task], policy="expert", episodes=cfg.episodes, episode_length=cfg.episode_length,
                              schedule="fixed", max_hold=cfg.dt, seed=cfg.seed, out=store, workers=1))
    d4rl, mn = root / f"{task}-episodes.hdf5", root / f"{task}-minari"
    for fmt, shape, path in (("d4rl", "episodes", d4rl), ("minari", "episodes", mn)):
        if not path.exists():
            export(ExportConfig(store=store, dt=[cfg.dt], format=fmt, shape=shape, out=path))
    env = TawmEnv(task, dt=cfg.dt, duration=cfg.episode_length)
    seeds = [episode_seed(2, task, i) for i in range(cfg.eval_episodes)]
    expert = Expert(task)
    expert_wins = score(env, lambda o: expert.act(o, cfg.dt), seeds)

    bc = train_bc(cfg, d4rl)
    row = {"task": task, "store_episodes": cfg.episodes, "bc_transitions": bc["transitions"],
           "bc_steps": cfg.bc_steps, "bc_fit_s": bc["fit_s"], "eval_episodes": cfg.eval_episodes,
           "expert_success": expert_wins, "bc_success": score(env, bc["act"], seeds)}
    if cfg.contrast:
        default, chains = root / f"{task}-default.zarr", root / f"{task}-default-chains.hdf5"
        if not default.exists():
            collect(CollectConfig(task=[task], episodes=cfg.episodes, episode_length=cfg.episode_length,
                                  seed=cfg.seed, out=default, workers=1))
        if not chains.exists():
            export(ExportConfig(store=default, dt=[cfg.dt], format="d4rl", shape="chains", out=chains))
        other = train_bc(cfg, chains)
        row["default_store"] = {"bc_transitions": other["transitions"], "chains": other["chains"],
                                "bc_success": score(env, other["act"], seeds)}
    from tawm_data.exports.minari import dataset_id

    return {**row, "minari": minari_counts(mn, dataset_id(task, cfg.dt)), "ppo": measure_ppo(cfg, task)}


def train_bc(cfg: OfflineRLConfig, path: Path) -> dict:
    """d3rlpy BC on a d4rl export of shape chains or episodes, read as docs/offline-rl.md does."""
    import d3rlpy
    import h5py

    f = {k: v[:] for k, v in h5py.File(path).items() if isinstance(v, h5py.Dataset)}
    data = d3rlpy.dataset.MDPDataset(f["observations"], f["actions"], f["rewards"], f["terminals"], f["timeouts"],
                                     action_space=d3rlpy.ActionSpace.CONTINUOUS, action_size=4)
    d3rlpy.seed(cfg.seed)
    bc = d3rlpy.algos.BCConfig().create(device="cpu")
    t0 = time.perf_counter()
    bc.fit(data, n_steps=cfg.bc_steps, n_steps_per_epoch=cfg.bc_steps, show_progress=False, save_interval=10**9,
           experiment_name="bc", with_timestamp=False, logger_adapter=d3rlpy.logging.NoopAdapterFactory())
    return {"transitions": data.transition_count, "chains": len(data.episodes),
            "fit_s": round(time.perf_counter() - t0, 1), "act": lambda o: bc.predict(o[None])[0]}


def measure_ppo(cfg: OfflineRLConfig, task: str) -> list[dict]:
    import gymnasium as gym
    from stable_baselines3 import PPO

    rows = []
    for dt in cfg.ppo_dt:
        env = gym.make(f"tawm_data.envs:tawm/{task}", dt=dt, duration=cfg.episode_length)
        model = PPO("MlpPolicy", env, seed=cfg.seed, device="cpu", verbose=0)
        t0 = time.perf_counter()
        model.learn(total_timesteps=cfg.ppo_steps)
        wall = time.perf_counter() - t0
        rows.append({"dt_ms": round(dt * 1000, 3), "steps": model.num_timesteps, "wall_s": round(wall, 1),
                     "steps_per_s": round(model.num_timesteps / wall, 1)})
        env.close()
    return rows


def main() -> None:
    cfg = tyro.cli(OfflineRLConfig)
    import torch

    torch.set_num_threads(1)  # the figures are for one core
    with tempfile.TemporaryDirectory() as tmp:
        root = cfg.out or Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        for task in cfg.task:
            print(json.dumps(measure_task(cfg, task, root)), flush=True)


if __name__ == "__main__":
    main()
