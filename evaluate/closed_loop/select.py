"""``python -m evaluate.closed_loop.select``: choose a run's checkpoint by closed-loop success on
validation seeds.

The held-out model loss falls steadily while the prior's success swings between checkpoints, so
this scores every saved checkpoint's controller and links the best as
``checkpoints/best_closed_loop.pt``. It uses the simulator: say so beside any figure it selected.
Outputs go to ``RUN/selection/``; a rerun keeps finished cells.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pandas as pd
import tyro

from evaluate.closed_loop.cli import ClosedLoopConfig, run
from evaluate.closed_loop.report import wilson
from evaluate.common.outputs import write_provenance
from tawm_data.common.errors import cli_main
from tawm_data.common.units import Seconds
from tawm_models.checkpoint import checkpoint_name, saved_checkpoints
from tawm_models.planner import MPPIConfig

LINK = "best_closed_loop.pt"


@dataclass
class SelectConfig:
    """Closed-loop checkpoint selection of one training run on validation seeds."""

    run: Path
    """A run folder of python -m tawm_models.train (its checkpoints/update_*.pt are scored)."""
    seeds: list[int] = field(default_factory=lambda: [1])
    """Validation seeds (episode layouts): never the seeds whose success you report."""
    episodes: int = 20
    """Episodes per checkpoint, Δt and seed."""
    dt_grid: list[str] = field(default_factory=lambda: ["10ms", "20ms", "25ms", "30ms", "50ms"])
    """Control periods the success is averaged over (the closed-loop targets' 10-50 ms)."""
    episode_length: Seconds = 2.5
    """Simulated duration of an episode."""
    decisions: int = 0
    """Agent steps per episode (0: --episode-length alone); the longer of the two holds."""
    controller: Literal["policy", "mppi"] = "policy"
    """What is scored: the policy prior alone (fast) or MPPI with the model."""
    mppi: MPPIConfig = field(default_factory=MPPIConfig)
    """MPPI settings when --controller mppi."""
    workers: int = 1
    """Local worker processes (1: in this process)."""
    threads: int = 1
    """Torch CPU threads per cell."""
    progress: bool = True
    """Show a tqdm bar over cells."""


def score(episodes: pd.DataFrame) -> pd.DataFrame:
    """Success at any step over the grid per checkpoint, with Wilson's 95 % CI; best first."""
    rows = []
    for label, g in episodes.groupby("model"):
        k, n = int(g.success_any.sum()), len(g)
        lo, hi = wilson(k, n)
        rows.append({"update": int(label[1:]), "success": k / n, "ci_low": lo, "ci_high": hi, "episodes": n})
    return pd.DataFrame(rows).sort_values(["success", "update"], ascending=False, ignore_index=True)


def select(cfg: SelectConfig) -> dict:
    """Score every checkpoint, write the selection and link the best; returns it."""
    checkpoints = saved_checkpoints(cfg.run)
    out = cfg.run / "selection"
    loop = ClosedLoopConfig(models=[f"u{p.stem.split('_')[1]}={p}" for p in checkpoints], dt_grid=cfg.dt_grid,
                            episodes=cfg.episodes, seeds=cfg.seeds, episode_length=cfg.episode_length,
                            decisions=cfg.decisions,
                            controllers=[cfg.controller], fixed_modes=["direct"], mppi=cfg.mppi, out=out,
                            workers=cfg.workers, threads=cfg.threads, progress=cfg.progress)
    paths = run(loop)
    ranked = score(pd.read_csv(paths["episodes_csv"]))
    ranked.to_csv(out / "selection.csv", index=False)
    best = ranked.iloc[0]
    chosen = checkpoints[0].with_name(checkpoint_name(int(best["update"])))
    link = chosen.with_name(LINK)
    tmp = link.with_name(LINK + ".tmp")
    tmp.unlink(missing_ok=True)
    os.link(chosen, tmp)
    os.replace(tmp, link)
    write_provenance(out / "provenance.json", cfg, chosen=chosen.name)
    return {"chosen": chosen, "success": float(best.success), "table": out / "selection.csv", "link": link}


@cli_main
def main() -> None:
    cfg = tyro.cli(SelectConfig)
    got = select(cfg)
    print(f"selected {got['chosen'].name} (validation success {got['success']:.3f} over {', '.join(cfg.dt_grid)}, "
          f"seeds {' '.join(map(str, cfg.seeds))}) -> {got['link']}; table: {got['table']}")


if __name__ == "__main__":
    main()
