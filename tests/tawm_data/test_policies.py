"""The scripted expert holds its command without overshooting its waypoint at any control period."""

import numpy as np
import pytest

from tawm_data.recording.policies import LONG_HOLD, LONG_HOLD_ABOVE, NATIVE_DT, Expert, LongHold


def _observations(task: str, n: int = 20) -> np.ndarray:
    """Observations along a random walk of the hand (the recorder's stepping, 12.5 ms holds)."""
    from tawm_data.envs.ours import TawmEnv

    env = TawmEnv(task, dt=NATIVE_DT, physics_dt=0.0005, duration=n * NATIVE_DT)
    rng = np.random.default_rng(0)
    out = [env.reset(seed=0)[0]]
    for _ in range(n):
        out.append(env.step(rng.uniform(-1, 1, size=4))[0])
    return np.asarray(out, dtype=np.float64)


@pytest.mark.parametrize("task", ["lever-pull-v3", "handle-pull-v3", "sweep-into-v3"])
def test_a_long_hold_moves_the_hand_target_no_further_than_the_waypoint(task):
    expert = Expert(task)
    policy = expert.policy
    over_before = 0
    for obs in _observations(task):
        parsed = policy._parse_obs(obs)
        gap = np.abs(policy._desired_pos(parsed) - parsed["hand_pos"])
        for hold in (0.025, 0.05, 0.1, 0.5):
            settings = LONG_HOLD.get(task, LongHold()) if hold > LONG_HOLD_ABOVE else LongHold()
            moved = np.abs(expert.act(obs, hold)[:3]) / 100 * hold / NATIVE_DT  # docs/design.md §2
            assert (moved <= np.minimum(settings.fraction * gap, settings.max_move) + 1e-9).all()
            native = np.abs(expert.act(obs, NATIVE_DT)[:3]) / 100 * hold / NATIVE_DT
            over_before += int((native > gap + 1e-9).any())
        assert np.array_equal(expert.act(obs, NATIVE_DT), expert.act(obs, 0.005))  # short holds: unchanged
    assert over_before > 0  # the unscaled command does overshoot: the test can fail


def test_sweep_into_keeps_its_gripper_open_while_a_long_hold_lowers_the_hand_onto_the_cube():
    from tawm_data.envs.ours import TawmEnv

    expert = Expert("sweep-into-v3")
    obs = TawmEnv("sweep-into-v3", dt=0.3, physics_dt=0.0025, duration=3.0).reset(seed=3)[0]
    hand, cube = obs[:3], obs[4:7]
    assert np.linalg.norm(hand[:2] - cube[:2]) < 0.04 < hand[2] - cube[2] < 0.15  # right above it: descend
    assert expert.act(obs, NATIVE_DT)[3] > 0 and expert.act(obs, 0.3)[3] == -1.0  # natively it closes at once
    assert expert.act(obs, LONG_HOLD_ABOVE)[3] > 0  # up to 50 ms holds it acts as the default study recorded it
