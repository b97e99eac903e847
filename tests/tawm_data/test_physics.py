import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tawm_data.recording.physics import mocap_delta, mocap_path

LOW, HIGH = np.array([-0.2, 0.5, 0.06]), np.array([0.2, 0.7, 0.6])


def _sequential(start, delta, n):
    out, pos = np.empty((n, 3)), start.copy()
    for t in range(n):
        pos = np.clip(pos + delta, LOW, HIGH)
        out[t] = pos
    return out


@settings(max_examples=200, deadline=None)
@given(
    start=st.lists(st.floats(-0.3, 0.8), min_size=3, max_size=3),
    action=st.lists(st.floats(-1, 1), min_size=3, max_size=3),
    n=st.integers(1, 400),
    h=st.sampled_from([0.0005, 0.001, 0.0025]),
)
def test_mocap_path_is_the_sequential_clip_bit_for_bit(start, action, n, h):
    start = np.array(start)
    delta = mocap_delta(np.array(action + [0.0]), h)
    assert np.array_equal(mocap_path(start, delta, n, LOW, HIGH), _sequential(start, delta, n))


def test_mocap_displacement_per_native_period_matches_metaworld():
    # 25 steps of 0.5 ms move the target as far as one native env.step (a / 100).
    a = np.array([1.0, -0.5, 0.25, 0.0])
    assert np.allclose(25 * mocap_delta(a, 0.0005), a[:3] / 100)
