"""The reason the recorder exists: every row replays bit for bit, every frame is Meta-World's."""

import mujoco
import numpy as np
import pytest

from tawm_data.recording import physics
from tawm_data.recording.frames import frame_spec
from tawm_data.recording.recorder import Recorder
from tawm_data.recording.tasks import PAPER_TASKS, make_env, reset_to_layout


def _record(task, behaviour="random-ou", h=0.0005, duration=0.15, seed=3):
    env = make_env(task)
    rec = Recorder(task, h, env, frame_spec(env))
    return rec, rec.record(seed, behaviour, duration, "loguniform", 0.02)


@pytest.mark.parametrize("task", PAPER_TASKS)
def test_every_row_replays_bit_for_bit_and_frames_are_metaworlds(task):
    rec, ep = _record(task)
    assert rec.spec is not None, "the paper's tasks use the fast index-gather frames"
    env = make_env(task)
    reset_to_layout(env, ep.rand_vec, rec.h)
    for i in range(ep.n_rows):
        physics.set_state(env, ep.sim_state[i])
        mujoco.mj_kinematics(env.model, env.data)
        expected = np.asarray(env._get_curr_obs_combined_no_goal(), dtype=np.float32)
        assert np.array_equal(ep.frame[i], expected), f"frame differs at row {i}"
        if i + 1 < ep.n_rows:
            physics.physics_step(env, ep.action[i], rec.h)
            assert np.array_equal(physics.get_state(env), ep.sim_state[i + 1]), f"replay differs at row {i}"


def test_layout_rebuilds_from_rand_vec_and_goal_matches():
    rec, ep = _record("assembly-v3", behaviour="expert", h=0.001)
    env = make_env("assembly-v3")
    reset_to_layout(env, ep.rand_vec, rec.h)
    assert np.array_equal(physics.get_state(env), ep.sim_state[0])
    assert np.array_equal(np.asarray(env._get_pos_goal()), ep.goal)


def test_kinematics_before_a_step_leaves_it_bit_identical():
    env = make_env("lever-pull-v3")
    reset_to_layout(env, make_env_layout(env), 0.0005)
    s0 = physics.get_state(env)
    a = np.array([0.3, -0.2, 0.5, 1.0], dtype=np.float32)
    physics.physics_step(env, a, 0.0005)
    plain = physics.get_state(env)
    physics.set_state(env, s0)
    mujoco.mj_kinematics(env.model, env.data)
    physics.physics_step(env, a, 0.0005)
    assert np.array_equal(physics.get_state(env), plain)


def make_env_layout(env):
    from tawm_data.recording.tasks import draw_layout

    return draw_layout(env, np.random.default_rng(0))


def test_fallback_frames_equal_gathered_frames():
    env = make_env("sweep-into-v3")
    rec = Recorder("sweep-into-v3", 0.0005, env, frame_spec(env))
    ep = rec.record(5, "random", 0.05, "grid", 0.01)
    assert np.array_equal(rec._frames_fallback(ep.sim_state).astype(np.float32), ep.frame)


def test_tasks_without_a_gather_spec_fall_back_to_metaworlds_frame():
    env = make_env("dial-turn-v3")
    assert frame_spec(env) is None  # its object position is computed from a joint angle
    rec = Recorder("dial-turn-v3", 0.001, env, None)
    ep = rec.record(1, "random", 0.03, "loguniform", 0.01)
    check = make_env("dial-turn-v3")
    reset_to_layout(check, ep.rand_vec, 0.001)
    for i in range(ep.n_rows):
        physics.set_state(check, ep.sim_state[i])
        mujoco.mj_kinematics(check.model, check.data)
        assert np.array_equal(ep.frame[i], np.asarray(check._get_curr_obs_combined_no_goal(), dtype=np.float32))


def test_a_mujoco_warning_discards_the_episode_and_the_summary_says_so():
    from tawm_data.collect import summary_line
    from tawm_data.recording.jobs import _write

    env = make_env("reach-v3")
    rec = Recorder("reach-v3", 0.001, env, frame_spec(env))
    ep = rec.record(0, "random", 0.01, "grid", 0.01)
    assert ep.discarded == ""
    env.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number = 1
    ep.discarded = rec._problem(ep.sim_state)
    assert "mjWARN_BADQACC" in ep.discarded
    report = {"episodes": 0, "skipped": 0, "rows": 0, "discarded": [], "success_by_kind": {}}
    _write(type("S", (), {"task": "reach-v3"})(), ep, report)
    assert "discarded 1: reach-v3 episode -1: MuJoCo warning mjWARN_BADQACC" in summary_line(report, 1.0)


def test_metaworlds_own_step_shows_the_goal():
    import warnings

    env = make_env("sweep-into-v3")
    reset_to_layout(env, make_env_layout(env), 0.0025)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        obs, *_ = env.step(np.zeros(4, dtype=np.float32))
    assert np.array_equal(obs[-3:], np.asarray(env._target_pos)) and np.any(obs[-3:] != 0)


def test_the_fast_quaternion_is_scipys_bit_for_bit_and_falls_back_where_scipy_would_orthogonalise():
    from scipy.spatial.transform import Rotation

    from tawm_data.recording.frames import matrix_to_quat

    rng = np.random.default_rng(0)
    quats = rng.normal(size=(300, 4))
    mats = np.empty((300, 9))
    for q, m in zip(quats / np.linalg.norm(quats, axis=1, keepdims=True), mats, strict=True):
        mujoco.mju_quat2Mat(m, q)  # how MuJoCo makes geom_xmat / site_xmat
    mats = mats.reshape(-1, 3, 3)
    for batch in (mats[:1], mats[:2], mats):
        assert np.array_equal(matrix_to_quat(batch), Rotation.from_matrix(batch).as_quat())
    skewed = mats[:2].copy()
    skewed[:, 0, 1] += 1e-6  # scipy orthogonalises these first: so must we
    assert np.array_equal(matrix_to_quat(skewed), Rotation.from_matrix(skewed).as_quat())
    assert not np.array_equal(matrix_to_quat(skewed), Rotation.from_matrix(skewed, assume_valid=True).as_quat())
    with pytest.raises(ValueError, match="determinant"):
        matrix_to_quat(-mats[:2])
