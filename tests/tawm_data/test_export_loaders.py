"""Exports loaded the way offline-RL libraries load them: every exact transition arrives.

d3rlpy (the optional ``d3rlpy`` extra) is used itself; D4RL cannot be installed beside
Meta-World 3, so :func:`qlearning_pairs` follows its ``qlearning_dataset`` loop: row i pairs with
row i+1 unless ``timeouts[i]`` (that row is skipped), and the last row never starts a pair.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from tawm_data import export as exp
from tawm_data.resampling.chains import chains, whole_episodes
from tawm_data.resampling.resample import Dataset
from tests.conftest import run_cli as run_cli_in_process


def run_cli(monkeypatch, capsys, *args) -> tuple[int, str, str]:
    return run_cli_in_process(monkeypatch, capsys, exp.main, "tawm_data.export", *args)


def _export(monkeypatch, capsys, store, out, *args) -> dict[str, np.ndarray]:
    code, text, err = run_cli(monkeypatch, capsys, store, *args, "--out", out)
    assert code == 0, err
    assert "episode loader keeps" in text  # the chain-length table comes with every export
    with h5py.File(out) as f:
        for key in ("row", "episode_cut", "observation_layout", "split_on", "loader", "shape"):
            assert f.attrs[key], key
        return {key: f[key][:] for key in ("observations", "next_observations", "actions", "rewards",
                                           "terminals", "timeouts", "infos/episode", "infos/row")}


def mdp_dataset(d3rlpy, observations, actions, rewards, terminals, timeouts):
    """d3rlpy's MDPDataset as the README's recipe builds it (continuous actions named)."""
    data = d3rlpy.dataset.MDPDataset(observations, actions, rewards, terminals, timeouts,
                                     action_space=d3rlpy.ActionSpace.CONTINUOUS, action_size=4)
    assert data.dataset_info.action_space == d3rlpy.ActionSpace.CONTINUOUS
    return data


def qlearning_pairs(d: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(observation, next observation) of every pair D4RL's ``qlearning_dataset`` builds."""
    i = np.flatnonzero(~d["timeouts"][:-1])
    return d["observations"][i], d["observations"][i + 1]


def _transitions(ds: Dataset, k: int) -> int:
    return int(chains(ds, k)[1].sum())


@pytest.mark.parametrize("dt", ["0.5ms", "5ms"])
def test_chains_file_loads_whole_in_qlearning_dataset_and_d3rlpy(tiny_store, tmp_path, monkeypatch, capsys, dt):
    ds = Dataset.load(tiny_store)
    k = ds.k_of(float(dt[:-2]) / 1000)
    d = _export(monkeypatch, capsys, tiny_store, tmp_path / "c.hdf5", "--dt", dt, "--format", "d4rl",
                "--shape", "chains")
    obs, nxt = qlearning_pairs(d)
    assert len(obs) == _transitions(ds, k)
    step = ~d["timeouts"]
    np.testing.assert_array_equal(nxt, d["next_observations"][step])  # pairs never cross chains
    np.testing.assert_array_equal(nxt, ds.obs_at(d["infos/row"][step] + k, k).astype(np.float32))
    d3rlpy = pytest.importorskip("d3rlpy")
    mdp = mdp_dataset(d3rlpy, d["observations"], d["actions"], d["rewards"], d["terminals"], d["timeouts"])
    assert mdp.transition_count == _transitions(ds, k)


def test_episodes_file_holds_whole_grid_episodes(grid_store, tmp_path, monkeypatch, capsys):
    ds = Dataset.load(grid_store)
    d = _export(monkeypatch, capsys, grid_store, tmp_path / "e.hdf5", "--dt", "2.5ms", "--format", "d4rl",
                "--shape", "episodes")
    start, steps = whole_episodes(ds, 5)
    assert len(start) >= 1 and d["timeouts"].sum() == len(start)
    assert np.array_equal(np.unique(d["infos/episode"]), ds.episode_of_row[start])
    rows = np.concatenate([s + 5 * np.arange(n + 1) for s, n in zip(start, steps, strict=True)])
    assert np.array_equal(d["infos/row"], rows)  # each from its reset to its end, final observation included
    assert len(qlearning_pairs(d)[0]) == int(steps.sum())
    d3rlpy = pytest.importorskip("d3rlpy")
    mdp = mdp_dataset(d3rlpy, d["observations"], d["actions"], d["rewards"], d["terminals"], d["timeouts"])
    assert mdp.size() == len(start) and mdp.transition_count == int(steps.sum())


def test_transitions_file_loads_whole_with_the_documented_recipes(tiny_store, tmp_path, monkeypatch, capsys):
    ds = Dataset.load(tiny_store)
    d = _export(monkeypatch, capsys, tiny_store, tmp_path / "t.hdf5", "--dt", "5ms", "--format", "d4rl")
    n = _transitions(ds, 10)
    assert len(d["observations"]) == n
    # The loss this guards against: an episode-based loader keeps L-1 of each chain's L transitions.
    assert len(qlearning_pairs(d)[0]) == n - len(chains(ds, 10)[0])
    d3rlpy = pytest.importorskip("d3rlpy")
    naive = mdp_dataset(d3rlpy, d["observations"], d["actions"], d["rewards"], d["terminals"], d["timeouts"])
    assert naive.transition_count == n - len(chains(ds, 10)[0])
    # The README's recipe: each row and its next observation as a 2-observation episode.
    pairs = np.stack([d["observations"], d["next_observations"]], axis=1).reshape(-1, 39)
    mdp = mdp_dataset(d3rlpy, pairs, np.repeat(d["actions"], 2, axis=0), np.repeat(d["rewards"], 2),
                      np.zeros(2 * n, dtype=bool), np.tile([False, True], n))
    assert mdp.transition_count == n


def test_minari_recovered_env_replays_the_exported_episodes(grid_store, tmp_path, monkeypatch, capsys):
    minari = pytest.importorskip("minari")
    monkeypatch.chdir(tmp_path)  # a relative --out, as people type it
    code, _, err = run_cli(monkeypatch, capsys, grid_store, "--dt", "2.5ms", "--format", "minari",
                           "--shape", "episodes", "--out", "minari")
    assert code == 0, err
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    data = minari.load_dataset("mw-lever-pull/dt-2p5ms-v0")
    assert data.storage.metadata["shape"] == "episodes" and "split_on" in data.storage.metadata
    env = data.recover_environment()
    assert env.unwrapped.dt == 0.0025 and env.unwrapped.physics_dt == 0.0005
    # The spec says how long an episode is (d3rlpy's get_minari needs it): 0.2 s episodes, 80 steps.
    assert env.spec.max_episode_steps == 80 == data.spec.env_spec.max_episode_steps
    seeds = [m.get("seed") for m in data.storage.get_episode_metadata(range(data.total_episodes))]
    assert data.total_episodes >= 1 and None not in seeds
    for ep, seed in zip(data.iterate_episodes(), seeds, strict=True):
        obs, _ = env.reset(seed=seed)
        replayed = [obs]
        for a in ep.actions:
            obs, *_ = env.step(a)
            replayed.append(obs)
        # One dtype in the env and the export: the same numbers, bit for bit.
        assert np.stack(replayed).dtype == ep.observations.dtype == env.observation_space.dtype
        np.testing.assert_array_equal(np.stack(replayed), ep.observations)
