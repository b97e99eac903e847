"""Hold schedules: the holds sum to the episode and have the lengths each schedule promises."""

import numpy as np
import pytest

from tawm_data.errors import UserError
from tawm_data.resample import sequence_starts
from tawm_data.schedule import aligned_periods, draw_holds, grid_periods

H = 0.0005


@pytest.mark.parametrize("kind", ["mixed", "aligned", "loguniform", "grid", "fixed"])
def test_holds_fill_the_episode_exactly(kind):
    holds, _ = draw_holds(kind, 12_501, H, 0.05, np.random.default_rng(0))
    assert holds.sum() == 12_501 and (holds >= 1).all() and holds.max() <= 100


def test_fixed_holds_every_action_for_max_hold_and_grid_uses_one_grid_period():
    holds, label = draw_holds("fixed", 5_001, H, 0.025, np.random.default_rng(1))
    assert label == "fixed:50" and (holds[:-1] == 50).all() and holds[-1] == 5_001 - 50 * (len(holds) - 1)
    holds, label = draw_holds("grid", 5_000, H, 0.05, np.random.default_rng(1))
    k = int(label.split(":")[1])
    assert k in grid_periods(H, 0.05) and (holds[:-1] == k).all()


def test_fixed_refuses_a_period_that_is_not_a_multiple_of_h():
    with pytest.raises(UserError, match="whole multiple of h"):
        draw_holds("fixed", 100, H, 0.0012, np.random.default_rng(0))
    with pytest.raises(UserError, match="unknown schedule"):
        draw_holds("sometimes", 100, H, 0.05, np.random.default_rng(0))


def _spaced_sequences(holds: np.ndarray, k: int, length: int = 3) -> int:
    """Starts of exact ``length``-step sequences at k, counted at least k rows apart."""
    rem = np.concatenate([np.arange(n, 0, -1) for n in holds])
    count, last = 0, -k
    for s in np.flatnonzero(sequence_starts(rem, k, length)):
        if s - last >= k:
            count, last = count + 1, s
    return count


def test_aligned_blocks_use_the_long_periods_and_give_the_long_dt_more_sequences_than_mixed():
    assert aligned_periods(H, 0.05) == [40, 60, 100] and aligned_periods(H, 0.025) == [40]
    assert aligned_periods(H, 0.004) == [5]  # nothing of 20-50 ms fits: the longest grid period (2.5 ms)
    holds, label = draw_holds("aligned", 12_500, H, 0.05, np.random.default_rng(0))
    assert label == "aligned" and set(holds[:-1].tolist()) <= {40, 60, 100}
    mixed, _ = draw_holds("mixed", 12_500, H, 0.05, np.random.default_rng(0))
    for k in (50, 60, 100):  # 25, 30, 50 ms
        assert _spaced_sequences(holds, k) >= 2 * _spaced_sequences(mixed, k)
    assert _spaced_sequences(holds, 2) >= 0.9 * _spaced_sequences(mixed, 2)  # 1 ms keeps its data
