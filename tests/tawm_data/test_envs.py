"""The Gymnasium envs: Gymnasium's own checks, determinism, bit-exact replay of stored episodes."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from tawm_data.common.errors import UserError
from tawm_data.envs import env_id
from tawm_data.envs.ours import TawmEnv
from tawm_data.envs.paper import PaperEnv
from tawm_data.storage.store import Store

TASK = "lever-pull-v3"


@pytest.mark.parametrize("make", [lambda: TawmEnv(TASK, dt=0.0025, physics_dt=0.0005, duration=0.05),
                                  lambda: PaperEnv(TASK, paper_dt=0.0035, n_steps=3)])
def test_gymnasium_env_checker_passes(make):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any complaint of the checker fails the test ...
        # ... except Meta-World's own unbounded object-pose bounds, which the checker flags.
        warnings.filterwarnings("ignore", message=".*observation space (minimum|maximum) value is")
        check_env(make(), skip_render_check=True)


def test_make_by_id_with_times_in_seconds_and_info():
    env = gym.make(f"tawm_data.envs:{env_id(TASK)}", dt=0.025, physics_dt=0.0005, duration=0.1)
    obs, info = env.reset(seed=7)
    assert obs.shape == (39,) and env.observation_space.contains(obs)
    steps = 0
    while True:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        steps += 1
        assert not terminated and isinstance(info["success"], bool)
        if truncated:
            break
    assert steps == 4 and info["time"] == pytest.approx(0.1)
    assert (info["control_dt"], info["physics_dt"], info["protocol"]) == (0.025, 0.0005, "ours")
    paper = gym.make("tawm-paper/lever-pull-v3", paper_dt=0.005, n_steps=2)
    _, info = paper.reset(seed=7)
    assert (info["control_dt"], info["physics_dt"], info["protocol"]) == (0.05, 0.0025, "tawm-paper")


def _rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, reward, *_ = env.step(a)
        out += [obs, np.array([reward])]
    return np.concatenate(out)


@pytest.mark.parametrize("cls,kwargs", [(TawmEnv, {"dt": 0.005, "physics_dt": 0.001, "duration": 0.1}),
                                        (PaperEnv, {"paper_dt": 0.001, "n_steps": 5})])
def test_same_seed_and_actions_give_the_same_episode_in_a_fresh_env(cls, kwargs):
    actions = np.random.default_rng(0).uniform(-1, 1, size=(5, 4)).astype(np.float32)
    a, b = cls(TASK, **kwargs), cls(TASK, **kwargs)
    first = _rollout(a, 3, actions)
    _rollout(a, 4, actions[::-1])  # an episode in between changes nothing
    assert np.array_equal(_rollout(a, 3, actions), first)
    assert np.array_equal(_rollout(b, 3, actions), first)
    assert not np.array_equal(_rollout(b, 5, actions), first)


def _replay(store_path, dt, max_steps=None):
    """Step the env through every stored episode whose holds all lie on the Δt grid (its first
    ``max_steps`` agent steps)."""
    from tawm_data.resampling.resample import Dataset

    ds = Dataset(Store(store_path))
    k = ds.k_of(dt)
    env = TawmEnv(ds.task, dt=dt, physics_dt=ds.physics_dt, duration=10.0)
    states = Store(store_path).load(("sim_state",))["sim_state"]
    seeds, layouts = Store(store_path).meta("seed"), Store(store_path).meta("rand_vec")
    replayed = 0
    for e, (start, end) in enumerate(zip(ds.starts, ds.ends, strict=True)):
        rows = np.arange(start, end - 1, k)
        if not (ds.rem[rows] >= k).all() or (end - 1 - start) % k:
            continue  # some hold is off the Δt grid: this episode is not one chain at Δt
        obs, _ = env.reset(seed=int(seeds[e]))
        assert np.array_equal(env.layout, layouts[e])
        assert np.array_equal(env.sim_state, states[start])
        for i in rows[:max_steps]:
            obs, reward, _, _, info = env.step(ds.action[i])
            j = i + k
            assert np.array_equal(env.sim_state, states[j]), f"episode {e}: state differs at row {j}"
            assert np.array_equal(obs.astype(np.float32), ds.obs_at(np.array([j]), k)[0].astype(np.float32))
            assert np.float32(reward) == ds.reward[j] and info["success"] == ds.success[j]
        replayed += 1
    return replayed


def test_stepping_reproduces_every_stored_episode_bit_for_bit_at_dt_h(tiny_store):
    # 0.25 s of each episode: its first holds of every length, and the policy's first decisions.
    assert _replay(tiny_store, Store(tiny_store).physics_dt, max_steps=500) == Store(tiny_store).n_episodes


def test_stepping_reproduces_grid_episodes_at_their_period(grid_store):
    store = grid_store
    schedules = [str(s) for s in Store(store).meta("schedule")]
    replayed = sum(_replay(store, k * 0.0005) for k in sorted({int(s.split(":")[1]) for s in schedules}))
    assert replayed >= len(schedules)  # every episode at its own period (and some at divisors of it)


def test_make_vec_steps_several_episodes_as_the_single_env_does():
    kwargs = {"dt": 0.01, "physics_dt": 0.001, "duration": 0.03}
    actions = np.random.default_rng(1).uniform(-1, 1, size=(3, 3, 4)).astype(np.float32)
    for mode in ("sync", "async"):
        vec = gym.make_vec(f"tawm_data.envs:{env_id(TASK)}", num_envs=3, vectorization_mode=mode, **kwargs)
        obs, _ = vec.reset(seed=[10, 11, 12])
        stacked = [obs]
        for a in actions:
            obs, *_ = vec.step(a)
            stacked.append(obs)
        vec.close()
        single = TawmEnv(TASK, **kwargs)
        for i in range(3):
            ref = [single.reset(seed=10 + i)[0]] + [single.step(a[i])[0] for a in actions]
            assert np.array_equal(np.stack(ref), np.stack(stacked)[:, i]), mode


@pytest.mark.parametrize("kwargs,message", [
    ({"task": "lever-pull"}, "did you mean 'lever-pull-v3'"),
    ({"task": TASK, "dt": 0.0012, "physics_dt": 0.0005}, "use 1ms or 1.5ms"),
    ({"task": TASK, "physics_dt": 0.005}, "use a value in [0.5ms, 2.5ms]"),
    ({"task": TASK, "dt": 25}, "times are in seconds in code"),
    ({"task": TASK, "dt": "25"}, "needs a unit"),
])
def test_bad_arguments_are_one_line_naming_the_fix(kwargs, message):
    with pytest.raises(UserError) as err:
        TawmEnv(**kwargs)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_an_unknown_id_is_gymnasiums_own_error():
    with pytest.raises(gym.error.NameNotFound, match="lever-pul"):
        gym.make("tawm_data.envs:tawm/lever-pul-v3")


def test_a_fresh_process_makes_the_env_by_module_id_and_by_spec_without_importing_tawm():
    import json
    import subprocess
    import sys
    from dataclasses import replace

    spec = replace(gym.spec(env_id(TASK)), kwargs={"task": TASK, "dt": 0.005, "physics_dt": 0.001})
    code = (
        "import sys, gymnasium as gym\n"
        "from gymnasium.envs.registration import EnvSpec\n"
        "a = gym.make('tawm_data.envs:tawm/lever-pull-v3', dt=0.025, physics_dt=0.0005)\n"
        "b = gym.make(EnvSpec.from_json(sys.argv[1]))  # what Minari's recover_environment does\n"
        "print(a.reset(seed=0)[1]['control_dt'], b.reset(seed=0)[1]['control_dt'])\n"
    )
    out = subprocess.run([sys.executable, "-c", code, spec.to_json()], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["0.025", "0.005"], out.stderr
    assert json.loads(spec.to_json())["entry_point"] == "tawm_data.envs.ours:TawmEnv"


def test_every_metaworld_task_has_both_ids():
    from tawm_data.recording.tasks import all_tasks

    for task in all_tasks():
        assert env_id(task) in gym.registry and env_id(task, "tawm-paper") in gym.registry


def test_time_arguments_may_be_strings_with_units():
    env = TawmEnv(TASK, dt="25ms", physics_dt="0.5ms", duration="0.1s")
    assert (env.control_dt, env.physics_dt, env.n_steps) == (0.025, 0.0005, 4)
