"""The hierarchical bootstrap: training-seed variance is in the interval, tasks are strata (never
resampled), and a seed's own episodes are resampled within it."""

from __future__ import annotations

import numpy as np
import pandas as pd

from evaluate.closed_loop.report import stratified_mean_ci
from evaluate.study import bootstrap


def _episodes(rates_by_task_seed: dict[tuple[str, int], float], n: int = 40) -> pd.DataFrame:
    return pd.DataFrame([{"task": t, "seed": s, "success_any": float(i < round(n * r))}
                         for (t, s), r in rates_by_task_seed.items() for i in range(n)])


def test_seed_variance_widens_the_interval_beyond_the_episodes_alone():
    spread = _episodes({("a", 0): 0.2, ("a", 1): 0.5, ("a", 2): 0.8})
    value, lo, hi = bootstrap.success_ci(spread, "success_any")
    strata = [g.success_any.to_numpy() for _, g in spread.groupby("seed")]
    v0, lo0, hi0 = stratified_mean_ci(strata)  # episodes resampled within seeds only
    assert np.isclose(value, 0.5) and np.isclose(v0, value)
    assert hi - lo > 2 * (hi0 - lo0)
    # The same episodes split evenly over the seeds: the seeds agree, and the interval is the episodes'.
    even = _episodes({("a", 0): 0.5, ("a", 1): 0.5, ("a", 2): 0.5})
    _, lo1, hi1 = bootstrap.success_ci(even, "success_any")
    assert hi1 - lo1 < hi - lo


def test_tasks_are_strata_not_resampled():
    # Each task constant (one always solved, one never): the mean is 0.5 in every replicate.
    ep = _episodes({("easy", 0): 1.0, ("easy", 1): 1.0, ("hard", 0): 0.0, ("hard", 1): 0.0})
    assert bootstrap.success_ci(ep, "success_any") == (0.5, 0.5, 0.5)


def test_a_seed_with_one_episode_has_no_interval():
    ep = _episodes({("a", 0): 1.0}, n=1)
    value, lo, hi = bootstrap.success_ci(ep, "success_any")
    assert value == 1.0 and np.isnan(lo) and np.isnan(hi)


def test_errors_resample_seeds_and_redraw_each_from_its_own_interval():
    cells = pd.DataFrame([{"task": "a", "seed": s, "value": v, "ci_low": v - 0.01, "ci_high": v + 0.01}
                          for s, v in enumerate((1.0, 2.0, 3.0))])
    value, lo, hi = bootstrap.error_ci(cells)
    assert value == 2.0 and 1.0 < lo < 2.0 < hi < 3.0
    one = cells.iloc[:1]
    value, lo, hi = bootstrap.error_ci(one)  # one seed: only its test episodes' noise
    assert value == 1.0 and 0.98 < lo < 1.0 < hi < 1.02
    bare = one.assign(ci_low=np.nan, ci_high=np.nan)  # a reference: one value, nothing to resample
    assert np.isnan(bootstrap.error_ci(bare)[1])
