"""The vectorised reward twins equal Meta-World's evaluate_state bit for bit, at every row."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from metaworld.utils import reward_utils

from tawm_data.recording import batch_labels as bl
from tawm_data.recording.evaluation import StateEvaluator, observation
from tawm_data.recording.frames import frame_spec
from tawm_data.recording.recorder import Recorder
from tawm_data.recording.tasks import make_env

H = 0.0025  # 2 500 rows per Meta-World-length episode: every branch below is reached
CAGING = {"handle-pull-v3": (0.022, 0.05, 0.01), "basketball-v3": (0.025, 0.06, 0.005),
          "pick-out-of-hole-v3": (0.015, 0.02, 0.03, None, 0.1)}
"""Tasks whose SawyerXYZEnv caging reward takes the object's frame position: its arguments."""


def _episode(task, seed, behaviour):
    env = make_env(task)
    rec = Recorder(task, H, env, frame_spec(env))
    ep = rec.record(seed, behaviour, 6.25, "aligned", 0.05, label=False)
    return rec, ep, rec._frames_fallback(ep.sim_state)


def _metaworld(rec, ep, frames):
    evaluate = StateEvaluator(rec.env)
    out = [evaluate(ep.sim_state[j], observation(frames, j, rec.k_native, ep.goal), ep.action[j - 1])
           for j in range(1, ep.n_rows)]
    return np.array([r for r, _ in out]), np.array([s for _, s in out])


@pytest.mark.parametrize("task", sorted(bl.BATCH_LABELS))
def test_twin_equals_evaluate_state_in_float64_at_every_row(task):
    fn = bl.BATCH_LABELS[task]
    successes = float32_rows = 0
    for seed, behaviour in [(1, "expert"), (2, "medium"), (3, "random")]:
        rec, ep, frames = _episode(task, seed, behaviour)
        rows = bl.Rows.from_states(rec.env, task, ep.sim_state, frames, ep.action)
        reward, success = fn(rec.env, rows)
        want_reward, want_success = _metaworld(rec, ep, frames)
        assert reward.dtype == np.float64 and np.array_equal(reward, want_reward), (behaviour, int((reward != want_reward).sum()))
        assert np.array_equal(success, want_success), behaviour
        successes += int(success.sum())
        if task in CAGING:  # Meta-World's float32 rows (see _caging_base) are exercised
            float32_rows += int(bl._caging_base(rec.env, rows, *CAGING[task])[2].sum())
    assert successes > 0, "the expert episode reaches success, so the success rule is exercised"
    assert task not in CAGING or float32_rows > 0


@pytest.mark.parametrize("task", sorted(bl.BATCH_LABELS))
def test_recorded_labels_from_the_gathered_rows_equal_the_per_row_path(task):
    env = make_env(task)
    rec = Recorder(task, H, env, frame_spec(env))
    ep = rec.record(4, "expert", 2.5, "aligned", 0.05)  # labels from the rows copied while stepping
    slow = rec.label_each_row(ep.sim_state, rec._frames_fallback(ep.sim_state), ep.action, ep.goal)
    assert np.isnan(ep.reward[0]) and not ep.success_row[0]
    assert np.array_equal(ep.reward, slow[0], equal_nan=True) and np.array_equal(ep.success_row, slow[1])


def test_tasks_without_a_twin_or_on_another_reward_version_take_the_per_row_path():
    env = make_env("reach-v3")
    assert bl.batch_label("reach-v3", env, np.zeros((2, 3)), np.zeros((2, 18)), np.zeros((2, 4))) is None
    env = make_env("lever-pull-v3")
    env.reward_function_version = "v1"
    assert bl.batch_label("lever-pull-v3", env, np.zeros((2, 3)), np.zeros((2, 18)), np.zeros((2, 4))) is None


finite = st.floats(-2.0, 2.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(x=st.lists(finite, min_size=1, max_size=8), lower=st.floats(0.0, 0.5), width=st.floats(0.0, 0.5),
       margin=st.one_of(st.just(0.0), st.floats(0.0, 2.0)), sigmoid=st.sampled_from(["long_tail", "gaussian"]))
def test_tolerance_twin_equals_metaworlds_per_element(x, lower, width, margin, sigmoid):
    upper = lower + width
    got = bl.tolerance(np.array(x), lower, upper, margin, sigmoid)
    want = [reward_utils.tolerance(v, bounds=(lower, upper), margin=margin, sigmoid=sigmoid) for v in x]
    assert np.array_equal(got, np.array(want, dtype=np.float64))


@settings(max_examples=200, deadline=None)
@given(a=st.floats(0.0, 1.0), b=st.floats(0.0, 1.0))
def test_hamacher_twin_equals_metaworlds(a, b):
    assert bl.hamacher(np.array([a]), np.array([b]))[0] == reward_utils.hamacher_product(a, b)


def test_sweep_into_twin_follows_pads_that_are_not_live_views():
    """Meta-World takes sweep-into's initial pads as views of the live positions; if they were copies
    (another Meta-World version), the twin must use the copies as evaluate_state would."""
    rec, ep, frames = _episode("sweep-into-v3", 2, "expert")
    env = rec.env
    assert bl._is_live(env, env.init_left_pad)
    env.init_left_pad, env.init_right_pad = np.array(env.init_left_pad), np.array(env.init_right_pad) + 0.01
    reward, _ = bl.BATCH_LABELS["sweep-into-v3"](env, bl.Rows.from_states(env, "sweep-into-v3", ep.sim_state, frames, ep.action))
    assert np.array_equal(reward, _metaworld(rec, ep, frames)[0])
