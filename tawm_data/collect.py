"""``python -m tawm_data.collect``: record Meta-World episodes at physics step h into Zarr stores.

With no arguments it records the small default dataset (three of the paper's tasks, the paper's
MTS3 behaviour mix) under ``./data/``.
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import tyro

from tawm_data.common.errors import UserError, cli_main, on_interrupt
from tawm_data.common.executors import check_scheduler, check_workers
from tawm_data.common.paths import check_writable
from tawm_data.common.units import Seconds, SecondsList, format_ms, steps_of
from tawm_data.recording.budget import check_fits
from tawm_data.recording.jobs import plan_jobs, run_jobs
from tawm_data.recording.schedule import SCHEDULES, WHOLE_PERIODS, PeriodDraw
from tawm_data.recording.tasks import MAX_PHYSICS_DT, MIN_PHYSICS_DT, check_task
from tawm_data.storage.integrity import verify
from tawm_data.storage.store import Store

DEFAULT_TASKS = ["lever-pull-v3", "sweep-into-v3", "handle-pull-v3"]


@dataclass
class CollectConfig:
    """Record Meta-World v3 episodes at physics step h (docs/design.md §2-§4)."""

    task: list[str] = field(default_factory=lambda: list(DEFAULT_TASKS))
    """Meta-World v3 task names. With several, --out is a folder with one <task>.zarr each."""
    policy: str = "mix"
    """Behaviour: random, random-ou, expert, medium, checkpoint:PATH (a model's policy prior) or mix."""
    mix: str = "random=0.1,medium=0.2,expert=0.7"
    """With --policy mix: episode fractions per behaviour (default: the paper's MTS3 data)."""
    episodes: int = 100
    """Episodes per task; 100 gives the trainer's stratified 74/6/20 split (docs/decisions.md)."""
    physics_dt: Seconds = 0.0005
    """Physics step h, in [0.5ms, 2.5ms]."""
    episode_length: Seconds = 6.25
    """Simulated duration of an episode (default: Meta-World's 500 steps x 12.5 ms)."""
    schedule: str = "aligned"
    """Hold schedule: aligned, mixed, loguniform, grid, fixed or period (tawm_data.recording.schedule)."""
    max_hold: Seconds = 0.05
    """Longest hold (control period) drawn by the schedule; fixed: every hold."""
    min_hold: Seconds = 0.01
    """Shortest control period of --schedule period."""
    period_draw: Literal["loguniform", "uniform", "choice"] = "loguniform"
    """How --schedule period draws an episode's period: on [--min-hold, --max-hold], or among --periods."""
    periods: SecondsList = field(default_factory=list)
    """The periods of --period-draw choice, each equally likely."""
    decisions: int = 0
    """Decisions per episode of period, fixed, grid; an episode lasts max(decisions x period, --episode-length)."""
    stop_on_success: bool = False
    """End an episode at its first success (on the native 12.5 ms grid)."""
    seed: int = 0
    """Seed of the whole store: same arguments, same bytes in every array."""
    out: Path = Path("data")
    """Store path (one task) or folder of stores (several tasks)."""
    workers: int = 0
    """Worker processes (0: one per CPU core)."""
    scheduler: str | None = None
    """Address of a Dask scheduler to run episodes on instead of local processes (dask extra)."""
    resume: bool = False
    """Finish an interrupted run with the same arguments."""
    overwrite: bool = False
    """Replace existing stores."""

    def identity(self) -> dict:
        """The arguments that determine the stores' contents (stored as the ``config`` attr)."""
        keep = ("policy", "mix", "episodes", "physics_dt", "episode_length", "schedule", "max_hold",
                "stop_on_success", "seed")
        out = {k: v for k, v in asdict(self).items() if k in keep}
        if self.schedule == "period":
            out.update(min_hold=self.min_hold, period_draw=self.period_draw, periods=list(self.periods))
        if self.decisions:  # stores recorded before the option keep their identity
            out["decisions"] = self.decisions
        return out

    def period(self) -> PeriodDraw:
        """The period schedule's draw and the episode length in decisions."""
        return PeriodDraw(self.min_hold, self.max_hold, self.period_draw, tuple(self.periods), self.decisions)


def parse_mix(policy: str, mix: str) -> dict[str, float]:
    from tawm_data.recording.policies import KINDS

    if policy.startswith("checkpoint:"):
        from tawm_data.recording.policies import checkpoint_policy

        checkpoint_policy(policy)  # fails here, before anything is written, if it cannot load
        return {policy: 1.0}
    if policy != "mix":
        if policy not in KINDS:
            raise UserError(f"unknown --policy {policy!r}: use one of {', '.join(KINDS)}, checkpoint:PATH or mix")
        return {policy: 1.0}
    fractions = {}
    for part in mix.split(","):
        name, _, value = part.partition("=")
        try:
            fractions[name.strip()] = float(value)
        except ValueError:
            raise UserError(f"--mix entry {part!r} is not NAME=FRACTION (e.g. expert=0.7)") from None
    unknown = set(fractions) - set(KINDS)
    if unknown:
        raise UserError(f"--mix names unknown behaviour {sorted(unknown)}; use {', '.join(KINDS)}")
    total = sum(fractions.values())
    if any(v < 0 for v in fractions.values()) or abs(total - 1.0) > 1e-6:
        raise UserError(f"--mix fractions must be >= 0 and sum to 1 (they sum to {total:g})")
    return fractions


def store_paths(cfg: CollectConfig) -> dict[str, Path]:
    if len(cfg.task) == 1 and cfg.out.suffix == ".zarr":
        return {cfg.task[0]: cfg.out}
    return {t: cfg.out / f"{t}.zarr" for t in cfg.task}


def validate(cfg: CollectConfig) -> None:
    """Every check that needs no writing; raises UserError naming the problem and the fix."""
    if not MIN_PHYSICS_DT - 1e-12 <= cfg.physics_dt <= MAX_PHYSICS_DT + 1e-12:
        raise UserError(f"--physics-dt {format_ms(cfg.physics_dt)} is out of range: use a value in [0.5ms, 2.5ms]")
    if cfg.episodes <= 0:
        raise UserError(f"--episodes must be positive (got {cfg.episodes})")
    if cfg.episode_length < cfg.physics_dt:
        raise UserError("--episode-length must be at least one physics step")
    if cfg.max_hold < cfg.physics_dt:
        raise UserError("--max-hold must be at least one physics step")
    steps_of(cfg.max_hold, cfg.physics_dt, "--max-hold")  # holds are whole physics steps
    if cfg.schedule not in SCHEDULES:
        raise UserError(f"unknown --schedule {cfg.schedule!r}: use one of {', '.join(SCHEDULES)}")
    _check_period(cfg)
    if cfg.resume and cfg.overwrite:
        raise UserError("--resume and --overwrite contradict each other: pick one")
    check_workers(cfg.workers)
    if cfg.scheduler:
        check_scheduler(cfg.scheduler)
    if not cfg.task:
        raise UserError("--task needs at least one Meta-World v3 task name")
    for t in cfg.task:
        check_task(t)
    parse_mix(cfg.policy, cfg.mix)
    for task, path in store_paths(cfg).items():
        check_writable(path, "--out")
        if path.exists():
            _check_existing(cfg, task, path)
    _check_size(cfg)


def _check_period(cfg: CollectConfig) -> None:
    if cfg.decisions < 0:
        raise UserError(f"--decisions must be >= 0 (got {cfg.decisions})")
    if cfg.decisions and cfg.schedule not in WHOLE_PERIODS:
        raise UserError(f"--decisions counts control periods, which --schedule {cfg.schedule} does not keep: "
                        f"use it with --schedule {', '.join(WHOLE_PERIODS)}, or give --episode-length alone")
    if cfg.schedule != "period":
        return
    if cfg.period_draw == "choice":
        if not cfg.periods:
            raise UserError("--period-draw choice needs --periods, e.g. --periods 10ms 25ms 50ms")
        for p in cfg.periods:
            steps_of(p, cfg.physics_dt, "--periods")
    elif not cfg.physics_dt - 1e-12 <= cfg.min_hold <= cfg.max_hold:
        raise UserError(f"--schedule period draws periods on [--min-hold, --max-hold]: need h <= --min-hold <= "
                        f"--max-hold (got {format_ms(cfg.min_hold)}, {format_ms(cfg.max_hold)})")


def _longest_episode(cfg: CollectConfig) -> float:
    """The longest an episode can last, seconds (for the disk check)."""
    if not cfg.decisions:
        return cfg.episode_length
    longest = cfg.period().longest() if cfg.schedule == "period" else cfg.max_hold
    return max(cfg.episode_length, cfg.decisions * longest)


def _check_size(cfg: CollectConfig) -> None:
    from tawm_data.recording.jobs import recorder_for  # builds the envs the collection uses anyway

    state_size = max(recorder_for(t, cfg.physics_dt).state_size for t in cfg.task)
    rows = round(_longest_episode(cfg) / cfg.physics_dt) + 1
    check_fits(cfg.out, cfg.episodes * len(cfg.task), rows, state_size, cfg.workers or os.cpu_count() or 1)


def _check_existing(cfg: CollectConfig, task: str, path: Path) -> None:
    if cfg.overwrite:
        return
    if not cfg.resume:
        raise UserError(f"{path} exists: pass --resume to finish it or --overwrite to replace it")
    store = Store(path, checked=False)
    if store.attrs.get("config") != cfg.identity() or store.task != task:
        stored = store.attrs.get("config", {})
        diff = sorted(k for k in cfg.identity() if stored.get(k) != cfg.identity()[k])
        raise UserError(f"{path} was recorded with other arguments ({', '.join(diff) or 'task'}); "
                        "--resume needs the same ones, or pass --overwrite")
    problems = verify(store, unfinished_ok=True)
    if problems:  # resuming would seal damaged rows under a fresh manifest
        raise UserError(f"{path} fails verification ({problems[0]}); --resume cannot repair it: "
                        "re-record it with --overwrite")


def collect(cfg: CollectConfig) -> dict[str, Store]:
    validate(cfg)
    for path in store_paths(cfg).values():
        if path.exists() and cfg.overwrite:
            shutil.rmtree(path)
    start = time.perf_counter()
    jobs = plan_jobs(cfg.task, cfg.episodes, cfg.seed, parse_mix(cfg.policy, cfg.mix))
    with on_interrupt(lambda: kept_line(cfg)):
        report = run_jobs(cfg, store_paths(cfg), jobs, workers=cfg.workers or os.cpu_count() or 1)
    wall = time.perf_counter() - start
    print(summary_line(report, wall))
    return {t: Store(p) for t, p in store_paths(cfg).items()}


def kept_line(cfg: CollectConfig) -> str:
    """What an interrupted run leaves (whole episodes only) and how to finish it."""
    kept = [f"{Store(p, checked=False).n_episodes} of {cfg.episodes} episodes in {p}"
            for p in store_paths(cfg).values() if p.exists()]
    return (f"kept {'; '.join(kept) or 'no episode'}; rerun the same command with --resume to finish "
            f"(--resume records only the missing episodes)")


def summary_line(report: dict, wall: float) -> str:
    by_kind = report["success_by_kind"]
    success = ", ".join(f"{k} {s}/{n}" for k, (s, n) in sorted(by_kind.items()))
    discarded = report["discarded"]
    disc = f"; discarded {len(discarded)}: " + "; ".join(discarded) if discarded else ""
    return (f"recorded {report['episodes']} episodes ({report['skipped']} already present), "
            f"{report['rows']} rows in {wall:.1f} s ({report['rows'] / max(wall, 1e-9):,.0f} rows/s); "
            f"success {success or 'n/a'}{disc}")


@cli_main
def main() -> None:
    collect(tyro.cli(CollectConfig))


if __name__ == "__main__":
    main()
