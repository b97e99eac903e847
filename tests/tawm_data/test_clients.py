"""Real clients on a tiny fixed-rate store: d3rlpy's ``get_minari`` and docs/offline-rl.md's loader
on our Minari export, Minari's own ``DataCollector`` on ``tawm/<task>``, and stable-baselines3's
``check_env`` and PPO at 10, 25 and 50 ms. The learning figures (BC against the scripted expert)
are ``scripts/offline_rl.py``'s, and the slow test below runs it on one task."""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from tawm_data import export as exp
from tawm_data.exports.minari import d3rlpy_dataset
from tests.conftest import record_store, run_cli

TASK = "drawer-close-v3"
ID = f"tawm_data.envs:tawm/{TASK}"


@pytest.fixture(scope="module")
def fixed_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """drawer-close, 3 expert episodes of 0.5 s at h = 0.5 ms, every hold 25 ms."""
    return record_store(tmp_path_factory.mktemp("stores") / "fixed.zarr", task=TASK, episodes=3, length=0.5,
                        policy="expert", schedule="fixed", max_hold=0.025)


def test_get_minari_loads_our_export_and_the_documented_loader_keeps_every_transition(
        fixed_store, tmp_path, monkeypatch, capsys):
    minari = pytest.importorskip("minari")
    d3rlpy = pytest.importorskip("d3rlpy")
    code, out, err = run_cli(monkeypatch, capsys, exp.main, "tawm_data.export", fixed_store, "--dt", "25ms",
                             "--format", "minari", "--out", tmp_path / "mn")
    assert code == 0, err
    assert "minari.MinariDataset(" in out and "dt-25ms-v0/data" in out  # where Minari's own class opens it
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "mn"))
    ident = "mw-drawer-close/dt-25ms-v0"
    data = minari.load_dataset(ident)
    episodes = list(data)
    # The fixed 25 ms store's phase-0 chains are its three whole episodes, 20 steps each.
    assert max(len(e.actions) for e in episodes) == 20 and data.total_steps == sum(len(e.actions) for e in episodes)
    got, env = d3rlpy.datasets.get_minari(ident)  # needs max_episode_steps in the exported spec
    assert env.spec.max_episode_steps == 20 and env.unwrapped.dt == 0.025
    # d3rlpy 2.8.0 concatenates each episode's L+1 observations against its L actions: every
    # episode after the first is read one observation off, and keeps L-1 transitions.
    assert got.transition_count == data.total_steps - data.total_episodes
    assert np.array_equal(got.episodes[0].observations, episodes[0].observations[:-1])
    assert not np.array_equal(got.episodes[1].observations[0], episodes[1].observations[0])
    mine = d3rlpy_dataset(episodes)
    assert mine.transition_count == data.total_steps
    for ours, ep in zip(mine.episodes, episodes, strict=True):
        assert np.array_equal(ours.observations, ep.observations) and np.array_equal(ours.actions[:-1], ep.actions)


def test_minaris_data_collector_records_the_env(tmp_path, monkeypatch):
    minari = pytest.importorskip("minari")
    pytest.importorskip("jax", reason="DataCollector needs minari[create]: pip install -e '.[minari]'")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    env = minari.DataCollector(gym.make(ID, dt=0.025, duration=0.1), record_infos=True)
    for seed in (0, 1):
        env.reset(seed=seed)
        while not env.step(env.action_space.sample())[3]:
            pass
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # author and code permalink unset
        data = env.create_dataset(dataset_id="tawm/drawer-close-collected-v0", algorithm_name="random")
    assert (data.total_episodes, data.total_steps) == (2, 8)
    assert data.spec.env_spec.max_episode_steps == 4 and data.recover_environment().unwrapped.dt == 0.025
    assert next(iter(data)).observations.dtype == np.float32


@pytest.mark.parametrize("dt", [0.01, 0.025, 0.05])
def test_stable_baselines3_checks_the_env_and_ppo_runs(dt):
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(ID, dt=dt, duration=0.2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any complaint fails ...
        warnings.filterwarnings("ignore", message=".*observation space (minimum|maximum) value is")  # ... but Meta-World's bounds
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        check_env(env.unwrapped)
    model = sb3.PPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=32)
    assert model.num_timesteps == 32


@pytest.mark.slow
def test_bc_on_a_fixed_rate_store_reaches_the_experts_success(tmp_path):
    pytest.importorskip("d3rlpy")
    pytest.importorskip("stable_baselines3")
    from scripts.offline_rl import OfflineRLConfig, measure_task

    row = measure_task(OfflineRLConfig(task=[TASK], ppo_steps=64, contrast=False), TASK, tmp_path)
    assert row["expert_success"] >= 8 and row["bc_success"] >= 0.8 * row["expert_success"]
