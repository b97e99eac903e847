"""The two protocols' envs step the simulator as documented (docs/design.md §2-§3, §7)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from tawm_data.common.errors import UserError
from tawm_data.envs.ours import TawmEnv
from tawm_data.envs.paper import PaperEnv, paper_pieces
from tawm_data.recording import physics
from tawm_data.recording.jobs import episode_seed
from tawm_data.recording.tasks import draw_layout, make_env, start_episode

TASK = "lever-pull-v3"


@pytest.fixture(scope="module")
def env():
    return make_env(TASK)


@pytest.mark.parametrize("paper_dt,pieces", [(0.001, (0.001, 0)), (0.0025, (0.0, 1)), (0.0035, (0.001, 1)),
                                             (0.03, (0.0, 12)), (0.05, (0.0, 20))])
def test_paper_pieces(paper_dt, pieces):
    rest, n = paper_pieces(paper_dt)
    assert (round(rest, 9), n) == pieces


@pytest.mark.parametrize("paper_dt", [0.001, 0.0025, 0.0035, 0.005])
def test_tawm_paper_protocol_runs_ten_dt_of_physics_per_agent_step(env, paper_dt):
    penv = PaperEnv(TASK, paper_dt, n_steps=3, metaworld_env=env)
    penv.reset(seed=0)
    calls = []  # (MuJoCo timestep, reward) of every native env.step
    native = type(env).step

    def recording(self, action):
        out = native(self, action)
        calls.append((self.model.opt.timestep, out[1]))
        return out

    rest, n = paper_pieces(paper_dt)
    a = np.array([0.3, -0.2, 0.1, 0.5])
    env.step = recording.__get__(env)
    try:
        for _ in range(3):
            calls.clear()
            t0, mocap0 = env.data.time, env.data.mocap_pos[0].copy()
            _, reward, _, _, _ = penv.step(a)
            assert env.data.time - t0 == pytest.approx(10 * paper_dt, abs=1e-12)
            expected = [rest] * 2 * (rest > 0) + [0.0025] * 2 * n  # remainder piece first
            assert [round(c[0], 9) for c in calls] == expected
            assert reward == pytest.approx(calls[-1][1] + calls[-2][1])  # the last wrapper step's
            # Meta-World moves the hand target a/100 per call whatever the timestep (in its box).
            target = np.clip(mocap0 + len(calls) * a[:3] / 100, env.mocap_low, env.mocap_high)
            assert np.allclose(env.data.mocap_pos[0], target)
    finally:
        del env.step
    assert penv.time == pytest.approx(3 * 10 * paper_dt)


def test_tawm_paper_observation_shows_the_goal(env):
    penv = PaperEnv(TASK, 0.0025, n_steps=2, metaworld_env=env)
    obs0, _ = penv.reset(seed=0)
    obs, *_ = penv.step(np.zeros(4))
    assert np.allclose(obs[-3:], env._get_pos_goal()) and np.allclose(obs0[-3:], obs[-3:]) and obs[-3:].any()


@pytest.mark.parametrize("paper_dt", [0.0025, 0.01])
def test_tawm_paper_previous_frame_is_metaworlds_or_one_agent_step_old(env, paper_dt):
    a = np.array([0.6, 0.4, -0.5, 1.0])
    runs = {}
    for previous in ("metaworld", "agent-step"):
        penv = PaperEnv(TASK, paper_dt, n_steps=3, metaworld_env=env, previous_frame=previous)
        runs[previous] = [penv.reset(seed=0)[0], *(penv.step(a)[0] for _ in range(3))]
    mw, ours = runs["metaworld"], runs["agent-step"]
    for i in range(1, 4):
        assert np.array_equal(mw[i][:18], ours[i][:18]) and np.array_equal(mw[i][36:], ours[i][36:])
        assert np.array_equal(ours[i][18:36], ours[i - 1][:18])  # the frame one agent step earlier
        assert not np.allclose(mw[i][18:36], mw[i - 1][:18])  # Meta-World's: 12.5 ms earlier, not 10·Δt
    with pytest.raises(UserError, match="previous_frame"):
        PaperEnv(TASK, paper_dt, metaworld_env=env, previous_frame="last")


def test_the_authors_mts3_warm_up_is_zero_action_steps_at_the_default_dt(env):
    plain = PaperEnv(TASK, 0.005, n_steps=2, metaworld_env=env)
    obs_plain, _ = plain.reset(seed=0)
    t_plain = env.data.time
    warm = PaperEnv(TASK, 0.005, n_steps=2, metaworld_env=env, warmup=3)
    obs, _ = warm.reset(seed=0)
    assert env.data.time - t_plain == pytest.approx(3 * 10 * 0.0025, abs=1e-12)  # three 25 ms agent steps
    assert len(warm.warmup_obs) == 4 and np.allclose(warm.warmup_obs[0], obs_plain) and np.equal(warm.warmup_obs[-1], obs).all()
    assert [a.tolist() for a in warm.warmup_act] == [[0.0] * 4] * 3 and warm.time == 0.0
    for _ in range(2):  # the episode's own steps still fit Meta-World's path budget
        warm.step(np.zeros(4))


def test_our_protocol_is_k_physics_steps_of_design_semantics(env):
    h, k = 0.0005, 5
    ours = TawmEnv(TASK, k * h, h, duration=0.05, metaworld_env=env)
    assert ours.n_steps == 20 and ours.control_dt == pytest.approx(k * h)
    seed = episode_seed(0, TASK, 1)
    obs, _ = ours.reset(seed=seed)
    ref = make_env(TASK)
    draw_layout(ref, np.random.default_rng(seed))  # the closed loop's layouts, as before the env
    start_episode(ref, h)
    rng = np.random.default_rng(0)
    for i in range(ours.n_steps):
        a = rng.uniform(-1.2, 1.2, size=4)  # out-of-range actions are clipped (docs/design.md §2)
        prev = obs
        obs, reward, _, truncated, info = ours.step(a)
        for _ in range(k):
            physics.physics_step(ref, physics.clip_action(a), h)
        # Bit-identical to the reference stepping, though every step was evaluated.
        assert np.array_equal(physics.get_state(env), physics.get_state(ref))
        assert ours.time == pytest.approx((i + 1) * k * h) and truncated == (i + 1 == ours.n_steps)
        assert np.array_equal(obs[18:36], prev[:18])  # the previous frame is Δt earlier
        mujoco.mj_kinematics(ref.model, ref.data)
        # float32, as the store keeps the frame (data/frame): the same number bit for bit.
        assert obs.dtype == np.float32
        assert np.array_equal(obs[:18], ref._get_curr_obs_combined_no_goal().astype(np.float32))
        assert np.isfinite(reward) and isinstance(info["success"], bool)


def test_every_protocol_meets_the_same_layouts(env):
    a = TawmEnv(TASK, 0.0125, 0.0005, 0.1, metaworld_env=env)
    a.reset(seed=episode_seed(3, TASK, 2))
    b = PaperEnv(TASK, 0.005, 2)
    b.reset(seed=episode_seed(3, TASK, 2))
    assert np.array_equal(a.layout, b.layout)
    a.reset(seed=episode_seed(3, TASK, 1))
    assert not np.array_equal(a.layout, b.layout)
