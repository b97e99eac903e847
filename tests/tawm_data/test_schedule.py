"""Hold schedules: the holds sum to the episode and have the lengths each schedule promises."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tawm_data.common.errors import UserError
from tawm_data.recording.schedule import (
    PeriodDraw,
    aligned_periods,
    draw_holds,
    episode_holds,
    grid_periods,
    period_of,
)
from tawm_data.resampling.resample import sequence_starts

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
    with pytest.raises(UserError, match="call episode_holds"):  # not mixed holds under a period label
        draw_holds("period", 100, H, 0.05, np.random.default_rng(0))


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


@settings(max_examples=40, deadline=None)
@given(kind=st.sampled_from(["mixed", "aligned", "loguniform", "grid", "fixed"]), seed=st.integers(0, 2**31),
       duration=st.floats(0.01, 3.0))
def test_episode_holds_leaves_the_older_schedules_as_they_were(kind, seed, duration):
    """Stores recorded before the period schedule draw the same holds from the same seed."""
    new, label = episode_holds(kind, duration, H, 0.05, np.random.default_rng(seed))
    old, old_label = draw_holds(kind, max(1, round(duration / H)), H, 0.05, np.random.default_rng(seed))
    assert label == old_label and np.array_equal(new, old)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), decisions=st.integers(0, 150), draw=st.sampled_from(["loguniform", "uniform"]))
def test_a_period_episode_is_whole_periods_within_the_range_and_never_shorter_than_its_duration(seed, decisions, draw):
    h, duration = 0.0025, 2.5
    period = PeriodDraw(0.01, 0.5, draw, decisions=decisions)
    holds, label = episode_holds("period", duration, h, 0.5, np.random.default_rng(seed), period)
    k = period_of(label)
    assert label.startswith("period:") and 4 <= k <= 200
    assert holds.sum() >= round(duration / h)
    if decisions:
        assert (holds == k).all() and len(holds) == max(decisions, -(-1000 // k))
    else:
        assert holds.sum() == 1000 and (holds[:-1] == k).all()


def test_period_choice_draws_only_the_listed_periods_and_loguniform_favours_short_ones():
    rng = np.random.default_rng(0)
    choice = PeriodDraw(periods=(0.01, 0.1, 0.5), draw="choice")
    ks = [choice.period_steps(0.0025, rng) for _ in range(300)]
    assert set(ks) == {4, 40, 200} and min(ks.count(k) for k in (4, 40, 200)) > 70
    logu = [PeriodDraw(0.01, 0.5).period_steps(0.0025, rng) for _ in range(2000)]
    below = np.mean(np.array(logu) * 0.0025 < np.sqrt(0.01 * 0.5))  # the log-midpoint, 70.7 ms
    assert 0.45 < below < 0.55
    uni = [PeriodDraw(0.01, 0.5, "uniform").period_steps(0.0025, rng) for _ in range(2000)]
    assert np.mean(np.array(uni) * 0.0025 < 0.255) == pytest.approx(0.5, abs=0.05)


def test_fixed_with_decisions_is_that_many_holds_and_other_labels_name_no_period():
    holds, label = episode_holds("fixed", 0.5, H, 0.025, np.random.default_rng(0), PeriodDraw(decisions=100))
    assert label == "fixed:50" and (holds == 50).all() and len(holds) == 100
    assert period_of("aligned") is None and period_of("loguniform") is None and period_of("grid:20") == 20
