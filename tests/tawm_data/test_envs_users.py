"""``tawm/<task>`` as Gymnasium users expect it: ``dt``, ``max_episode_steps``, float32
observations, collect's defaults, headless ``rgb_array`` rendering, one line for bad input."""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from tawm_data.common.errors import UserError
from tawm_data.envs import env_id
from tawm_data.envs.ours import TawmEnv
from tawm_data.envs.paper import PaperEnv

TASK = "drawer-close-v3"
ID = f"tawm_data.envs:{env_id(TASK)}"


@pytest.mark.parametrize("dt,steps", [(0.01, 50), (0.025, 20), (0.05, 10)])
def test_make_gives_dt_and_max_episode_steps(dt, steps):
    env = gym.make(ID, dt=dt, duration=0.5)
    assert env.unwrapped.dt == env.unwrapped.control_dt == dt
    assert env.spec.max_episode_steps == steps == env.unwrapped.n_steps
    again = gym.make(env.spec)  # from the spec alone, as Minari's recover_environment does
    assert again.spec.max_episode_steps == steps
    again.reset(seed=0)
    n = 1
    while not again.step(np.zeros(4, np.float32))[3]:
        n += 1
    assert n == steps  # the TimeLimit the spec adds and the env's own end agree
    assert gym.make(ID, dt=dt, duration=0.5, max_episode_steps=3).spec.max_episode_steps == 3


def test_observations_are_float32_in_both_protocols():
    for env in (TawmEnv(TASK, dt=0.025, duration=0.05), PaperEnv(TASK, paper_dt=0.0025, n_steps=2)):
        obs, _ = env.reset(seed=0)
        step = env.step(env.action_space.sample())[0]
        assert obs.dtype == step.dtype == env.observation_space.dtype == np.float32


def test_defaults_are_collects_so_a_default_store_export_recovers_the_same_env():
    from tawm_data.collect import CollectConfig

    env = gym.make(ID).unwrapped
    cfg = CollectConfig()
    assert (env.physics_dt, env.duration) == (cfg.physics_dt, cfg.episode_length)
    assert env.dt == 0.025 and env.spec.max_episode_steps == 250


@pytest.mark.parametrize("action,words", [
    ([np.nan, 0, 0, 0], "is not finite"), ([0, np.inf, 0, 0], "is not finite"), ([0, 0, 0], "give 4 numbers"),
])
@pytest.mark.parametrize("make", [lambda: TawmEnv(TASK, dt=0.025, duration=0.05),
                                  lambda: PaperEnv(TASK, paper_dt=0.0025, n_steps=2)])
def test_a_bad_action_is_one_line_and_does_not_step(make, action, words):
    env = make()
    env.reset(seed=0)
    before = env.time
    with pytest.raises(UserError) as err:
        env.step(np.array(action, dtype=np.float32))
    assert words in str(err.value) and "\n" not in str(err.value) and env.time == before


@pytest.mark.parametrize("kwargs,words", [
    ({"render_mode": "human"}, "use 'rgb_array'"),
    ({"render_mode": "rgb_array", "camera": "nowhere"}, "use one of topview, corner"),
    ({"render_mode": "rgb_array", "size": (4000, 480)}, "use at most 480x640"),
])
def test_bad_render_arguments_are_one_line(kwargs, words):
    with pytest.raises(UserError) as err:
        TawmEnv(TASK, **kwargs)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_without_a_render_mode_render_returns_none():
    env = TawmEnv(TASK, duration=0.05)
    env.reset(seed=0)
    assert env.render() is None and env.metadata["render_modes"] == ["rgb_array"]


RECORD = """
import sys, gymnasium as gym, numpy as np
from gymnasium.utils.env_checker import check_env
env = gym.make("tawm_data.envs:tawm/drawer-close-v3", dt=0.025, duration=0.25, render_mode="rgb_array")
check_env(env.unwrapped)  # its render check included
video = gym.wrappers.RecordVideo(env, sys.argv[1], episode_trigger=lambda e: True)
video.reset(seed=0)
frames, done = [env.render()], False
while not done:  # 10 steps of 25 ms, a frame after each
    done = video.step(np.zeros(4, np.float32))[3]
    frames.append(env.render())
video.close()
print(len(frames), frames[0].shape, frames[0].dtype, int(frames[0].std() > 10), env.metadata["render_fps"])
"""


@pytest.mark.skipif(not (ctypes.util.find_library("EGL") or ctypes.util.find_library("OSMesa")),
                    reason="no headless OpenGL library (apt-get install libegl1): rendering cannot be tested")
def test_record_video_writes_a_video_headless(tmp_path):
    pytest.importorskip("moviepy", reason="RecordVideo needs moviepy: pip install -e '.[video]'")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "PYOPENGL_PLATFORM")}
    out = subprocess.run([sys.executable, "-c", RECORD, str(tmp_path)], capture_output=True, text=True,
                         env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["11", "(480,", "480,", "3)", "uint8", "1", "40"], out.stdout
    videos = list(tmp_path.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
