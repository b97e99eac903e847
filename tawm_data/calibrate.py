"""``python -m tawm_data.calibrate``: calibrate the medium behaviour per task by measurement.

Per task the expert's action noise is bisected on [0, 2] until success falls in [30 %, 60 %] (at
most six measurements, on Meta-World's native 12.5 ms grid); the level closest to 45 % and every
level measured go to ``tawm_data/recording/medium_calibration.json``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tyro
from tqdm import tqdm

from tawm_data.common.errors import cli_main
from tawm_data.common.units import Seconds
from tawm_data.recording.evaluation import StateEvaluator, observation
from tawm_data.recording.jobs import episode_seed, recorder_for
from tawm_data.recording.policies import CALIBRATION_TABLE, MediumRecipe
from tawm_data.recording.tasks import check_task

NOISE_RANGE, MAX_STEPS = (0.0, 2.0), 6


@dataclass
class CalibrateConfig:
    """Measure expert-with-noise success per task and store the medium recipe."""

    task: list[str] = field(default_factory=lambda: ["lever-pull-v3", "sweep-into-v3", "handle-pull-v3"])
    """Tasks to calibrate."""
    episodes: int = 12
    """Episodes per noise level."""
    physics_dt: Seconds = 0.0005
    """Physics step h."""
    episode_length: Seconds = 6.25
    """Episode duration."""
    p_random: float = 0.05
    """Probability, per hold boundary, of starting a random segment."""
    seed: int = 12345
    """Seed of the calibration episodes (kept apart from collection seeds)."""
    out: Path = CALIBRATION_TABLE
    """Where the table is written (entries of other tasks are kept)."""


def success_rate(task: str, recipe: MediumRecipe | None, cfg: CalibrateConfig) -> float:
    """Fraction of episodes with success on the native grid (``recipe=None``: the expert)."""
    rec = recorder_for(task, cfg.physics_dt)
    hits = 0
    for i in range(cfg.episodes):
        kind = "expert" if recipe is None else "medium"
        ep = rec.record(episode_seed(cfg.seed, task, i), kind, cfg.episode_length, "mixed", 0.05, recipe, label=False)
        evaluate = StateEvaluator(rec.env)
        rows = range(rec.k_native, ep.n_rows, rec.k_native)
        hits += any(
            evaluate(ep.sim_state[j], observation(ep.frame.astype(np.float64), j, rec.k_native, ep.goal), ep.action[j - 1])[1]
            for j in rows
        )
    return hits / cfg.episodes


def calibrate(task: str, cfg: CalibrateConfig) -> dict:
    expert = success_rate(task, None, cfg)
    ladder: dict[float, float] = {}
    lo, hi = NOISE_RANGE
    for _ in tqdm(range(MAX_STEPS), desc=task, leave=False):
        noise = round((lo + hi) / 2, 4)
        ladder[noise] = success_rate(task, MediumRecipe(noise=noise, p_random=cfg.p_random), cfg)
        if 0.3 <= ladder[noise] <= 0.6:
            break
        lo, hi = (noise, hi) if ladder[noise] > 0.6 else (lo, noise)
    inside = {n: s for n, s in ladder.items() if 0.2 <= s <= 0.7}
    pool = inside or ladder
    noise = min(pool, key=lambda n: abs(pool[n] - 0.45))
    return {"noise": noise, "p_random": cfg.p_random, "segment_s": MediumRecipe().segment_s,
            "measured_success": pool[noise], "in_range": bool(inside), "episodes": cfg.episodes,
            "expert_success": expert, "ladder": {str(k): v for k, v in ladder.items()},
            "physics_dt": cfg.physics_dt, "episode_length": cfg.episode_length}


@cli_main
def main() -> None:
    cfg = tyro.cli(CalibrateConfig)
    for t in cfg.task:
        check_task(t)
    table = json.loads(cfg.out.read_text()) if cfg.out.exists() else {}
    table.setdefault("tasks", {})
    table["note"] = "written by python -m tawm_data.calibrate; see its docstring"
    for task in cfg.task:
        entry = calibrate(task, cfg)
        table["tasks"][task] = entry
        cfg.out.write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")
        print(f"{task}: expert {entry['expert_success']:.0%}, medium noise {entry['noise']} -> "
              f"{entry['measured_success']:.0%} ({'in' if entry['in_range'] else 'NOT in'} [20%, 70%])")


if __name__ == "__main__":
    main()
