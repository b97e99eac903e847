"""The closed-loop summary leads with success at any step, normalises return between random and
the expert, flags cells where the expert is no ceiling, and keeps the last-k success."""

import pandas as pd

from evaluate.closed_loop.cli import ClosedLoopConfig, run
from evaluate.closed_loop.report import EXPERT_CEILING, _last_k


def test_last_k_is_the_fraction_of_the_final_steps_in_success():
    assert _last_k("0001101", 4) == 0.75 and _last_k("1", 10) == 1.0 and _last_k(None, 3) != _last_k(None, 3)


def test_summary_headline_normalised_return_and_a_weak_expert(tmp_path):
    cfg = ClosedLoopConfig(tasks=["lever-pull-v3"], dt_grid=["25ms"], episodes=2, episode_length=0.1,
                           controllers=["expert", "random"], out=tmp_path, progress=False, last_k=2)
    paths = run(cfg)
    table = pd.read_csv(paths["csv"])
    norm = table[table.metric == "return_normalised"].set_index("controller").value
    assert norm["random"] == 0 and norm["expert"] == 1
    assert {"success_any", "success_final", "success_last_k"} <= set(table.metric)
    text = paths["summary"].read_text()
    first = text.index("### Success at any step (headline)")
    assert first < text.index("### Success at the last step") < text.index("### Return normalised")
    expert = table[(table.controller == "expert") & (table.metric == "success_any")].value.iloc[0]
    assert expert < EXPERT_CEILING  # 0.1 s is too short for the expert to pull the lever
    assert "The expert is no ceiling" in text and "lever-pull-v3 at 25 ms" in text
    assert paths["figure"].exists()


def test_settings_line_names_mppi_only_when_it_ran():
    from types import SimpleNamespace

    from evaluate.closed_loop.outputs import settings_line
    from tawm_models.planner import MPPIConfig

    plan = SimpleNamespace(physics_dt=0.0005)
    cfg = lambda controllers, **m: SimpleNamespace(  # noqa: E731
        mppi=MPPIConfig(**m), protocol="ours", episode_length=2.5, decisions=0, episodes=20, seeds=[2, 3], controllers=controllers)
    assert "MPPI" not in settings_line(cfg(["policy", "expert"]), plan)
    line = settings_line(cfg(["mppi"], iterations=2, prior_coef=300.0, prior_mean_traj=True), plan)
    assert "MPPI 2 iterations" in line and "prior-coef 300" in line and "prior mean trajectory" in line
