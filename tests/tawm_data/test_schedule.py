"""Hold schedules: the holds sum to the episode and have the lengths each schedule promises."""

import numpy as np
import pytest

from tawm_data.errors import UserError
from tawm_data.schedule import draw_holds, grid_periods

H = 0.0005


@pytest.mark.parametrize("kind", ["mixed", "loguniform", "grid", "fixed"])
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
