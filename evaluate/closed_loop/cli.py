"""``python -m evaluate.closed_loop``: closed-loop success vs Δt (the paper's Figures 3-5, 8).

For every task, Δt and evaluation seed it runs ``--episodes`` episodes with each controller (MPPI
with each model and mode, each policy prior, the scripted expert and random actions) and writes
tidy tables, a figure, ``summary.md`` and ``cells/`` (finished cells, skipped by a rerun) to ``--out``.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import tyro
from tqdm import tqdm

from evaluate.closed_loop.cells import Cell, read_results, run_cell, write_result
from evaluate.closed_loop.controllers import KINDS
from evaluate.closed_loop.plan import plan_cells
from tawm_data.common.errors import cli_main, on_interrupt
from tawm_data.common.units import Seconds, SecondsList
from tawm_models.planner import MPPIConfig


@dataclass
class ClosedLoopConfig:
    """Closed-loop success of world-model planners (and references) across control periods Δt."""

    models: list[str] = field(default_factory=list)
    """Checkpoints or run folders (PATH or LABEL=PATH); a shared label pools seeds. None: references only."""
    tasks: list[str] = field(default_factory=list)
    """Meta-World tasks (default: the models' tasks, or lever-pull-v3)."""
    dt_grid: list[str] = field(default_factory=lambda: ["paper"])
    """Δt values with units, or 'paper'; with --protocol tawm-paper the paper's Δt (agent step 10·Δt)."""
    protocol: Literal["ours", "tawm-paper"] = "ours"
    """ours: docs/design.md's stepping; tawm-paper: the authors' env.step wrapper, success at step 100."""
    episodes: int = 5
    """Episodes per cell, batched in one controller call per agent step."""
    seeds: list[int] = field(default_factory=lambda: [0])
    """Evaluation seeds (episode layouts and controller randomness)."""
    episode_length: Seconds = 2.5
    """Simulated duration of an episode (ours; default: 100 agent steps of 25 ms)."""
    decisions: int = 0
    """Agent steps per episode (ours; 0: --episode-length alone); the longer of the two holds."""
    physics_dt: Seconds | None = None
    """Physics step h (ours; default: the models' recording h, else 0.5ms)."""
    paper_steps: int = 100
    """Agent steps per episode (tawm-paper)."""
    paper_previous_frame: Literal["metaworld", "agent-step"] = "metaworld"
    """tawm-paper's observed previous frame: Meta-World's (12.5 ms earlier) or the stores' (one agent step earlier)."""
    controllers: list[Literal["mppi", "policy", "expert", "random"]] = field(default_factory=lambda: list(KINDS))
    """Which controllers run."""
    fixed_modes: list[Literal["direct", "adjusted"]] = field(default_factory=lambda: ["direct", "adjusted"])
    """Planning modes of fixed-Δt models: one application per step, or round(Δt/Δt_train)."""
    adjust: Literal["round", "ceil"] = "round"
    """The adjusted mode's count: round (docs/decisions.md) or ceil (the authors' planner)."""
    mts3: list[str] = field(default_factory=list)
    """Checkpoints without heads (MTS3's; PATH or LABEL=PATH) that MPPI plans with (App. D; closed_loop.paired)."""
    mts3_protocol: Literal["adapter", "authors"] = "adapter"
    """adapter: MTS3 on its Δt_train grid (docs/mts3.md); authors: their eval_mts3_multidt.py (tawm-paper)."""
    mts3_value: str | None = None
    """The fixed-Δt TD-MPC2 checkpoint whose reward, value and policy the --mts3 planners use."""
    plan_dt: SecondsList = field(default_factory=list)
    """Extra planning steps for time-aware models' MPPI."""
    mppi: MPPIConfig = field(default_factory=MPPIConfig)
    """MPPI settings (TD-MPC2's defaults)."""
    last_k: int = 10
    """Agent steps at an episode's end over which ``success_last_k`` is read."""
    out: Path = Path("results/closed_loop")
    """Output folder; finished cells in it are kept and not rerun."""
    overwrite: bool = False
    """Delete --out first (every cell reruns)."""
    workers: int = 1
    """Local worker processes (1: in this process)."""
    scheduler: str | None = None
    """Address of a Dask scheduler to run the cells on (the dask extra)."""
    threads: int = 1
    """Torch CPU threads per cell (0: torch's default)."""
    device: str = "auto"
    """Torch device of the models: auto, cpu, cuda or cuda:N."""
    progress: bool = True
    """Show a tqdm bar over cells."""


def run(cfg: ClosedLoopConfig) -> dict:
    """Validate every cell, run the unfinished ones, write tables, figure and summary; their paths."""
    plan = plan_cells(cfg)
    if cfg.overwrite and cfg.out.exists():
        shutil.rmtree(cfg.out)
    cells_dir = cfg.out / "cells"
    done = read_results(cells_dir, {c.cell_id for c in plan.cells})
    todo = [c for c in plan.cells if c.cell_id not in done]
    _execute(cfg, todo, cells_dir, done)
    from evaluate.closed_loop.outputs import write_outputs

    results = [done[c.cell_id] for c in plan.cells]
    return write_outputs(cfg, plan, results, skipped=len(plan.cells) - len(todo))


def _execute(cfg: ClosedLoopConfig, todo: list[Cell], cells_dir: Path, done: dict) -> None:
    """Run cells in the recorder's executor, writing each result as it is collected (<= 2·workers in flight)."""
    from tawm_data.common.executors import executor

    window = 2 * cfg.workers if cfg.workers > 1 or cfg.scheduler else 1  # inline: write each cell as it ends
    queue = list(todo)
    with executor(cfg.scheduler, cfg.workers) as pool, tqdm(total=len(todo), unit="cell", desc="closed loop",
                                                    disable=not cfg.progress) as bar:
        pending: list = []
        while queue or pending:
            while queue and len(pending) < window:
                cell = queue.pop(0)
                pending.append((cell, pool.submit(run_cell, cell)))
            cell, future = pending.pop(0)
            result = future.result()
            write_result(cells_dir, result)
            done[result["cell_id"]] = result
            bar.update(1)
            bar.set_postfix_str(f"{cell.task} {cell.controller.label} {result['wall_s']:.0f}s")


def kept_line(cfg: ClosedLoopConfig) -> str:
    """What an interrupted run leaves (finished cells) and how to continue it."""
    n = len(list((cfg.out / "cells").glob("*.json")))
    return f"kept {n} finished cells in {cfg.out / 'cells'}; rerun the same command to run only the others"


@cli_main
def main() -> None:
    cfg = tyro.cli(ClosedLoopConfig)
    with on_interrupt(lambda: kept_line(cfg)):
        paths = run(cfg)
    print(f"table: {paths['csv']} (+ .parquet); figure: {paths['figure']}; summary: {paths['summary']} "
          f"[{paths['cells']} cells, {paths['skipped']} reused]")

