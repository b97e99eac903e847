"""Checks every argument and lays out the cells of a closed-loop run; writes nothing.

Models are read from their checkpoints' metadata only (no network is built here, so worker
processes fork from a parent that has run no torch computation).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from evaluate.closed_loop.cells import Cell, file_sha256
from evaluate.closed_loop.controllers import ControllerSpec
from evaluate.closed_loop.paired import (
    check_paired_args,
    check_paired_value,
    paired_cell,
    paired_specs,
    read_paired,
)
from evaluate.common.grids import parse_grid
from tawm_data.common.errors import UserError
from tawm_data.common.executors import check_scheduler
from tawm_data.common.observation import ACTION_DIM, OBS_DIM
from tawm_data.common.paths import check_writable
from tawm_data.common.units import format_ms, steps_of
from tawm_data.recording.tasks import MAX_PHYSICS_DT, MIN_PHYSICS_DT, check_task
from tawm_models.loaded.periods import fixed_modes

DEFAULT_TASK = "lever-pull-v3"
DEFAULT_PHYSICS_DT = 0.0005


@dataclass(frozen=True)
class ModelEntry:
    """One checkpoint: what the evaluation needs of it."""

    label: str
    path: Path
    sha256: str
    task: str
    time_aware: bool
    train_dt: float | None
    dt_range: tuple[float, float]
    physics_dt: float
    value: str = ""
    """A paired planner's checkpoint of reward, value and policy; empty for a model that has its own."""
    window: int = 0
    """A paired planner's window H (its pairing's warm-up follows from it)."""


@dataclass
class Plan:
    cells: list[Cell]
    """Cells to run (each once)."""
    models: list[ModelEntry]
    physics_dt: float
    aliases: list[tuple[Cell, Cell]] = field(default_factory=list)
    """(cell, the cell whose result it shares): a fixed model's adjusted mode where it applies
    the model once per step is its direct mode."""
    notes: dict[str, str] = field(default_factory=dict)
    """'controller|dt_ms' -> a note for the table."""


def parse_model(arg: str) -> tuple[str | None, Path]:
    label, sep, path = arg.partition("=")
    return (label, Path(path)) if sep and label else (None, Path(arg))


def read_model(arg: str) -> ModelEntry:
    from tawm_models.loaded.describe import describe

    label, path = parse_model(arg)
    if not path.exists():
        raise UserError(f"model {path} not found: train one with python -m tawm_models.train")
    d = describe(path)
    if not d.plans_alone:
        raise UserError(f"{d.file} is a {d.kind!r} checkpoint, not a TD-MPC2 world model: MPPI needs "
                        "reward, value and policy heads (an MTS3 run plans as --mts3 PATH --mts3-value TDMPC2_PATH)")
    if (d.obs_dim, d.action_dim) != (OBS_DIM, ACTION_DIM):
        raise UserError(f"{d.file} takes {d.obs_dim}-D observations and {d.action_dim}-D actions; "
                        f"Meta-World's are {OBS_DIM}-D and {ACTION_DIM}-D")
    return ModelEntry(label or d.label, d.file, file_sha256(d.file), d.task, d.train_dt is None, d.train_dt,
                      d.dt_range, float(DEFAULT_PHYSICS_DT if d.physics_dt is None else d.physics_dt))


def _check_numbers(cfg) -> None:
    if cfg.episodes < 1 or not cfg.seeds or cfg.paper_steps < 1:
        raise UserError("--episodes and --paper-steps must be at least 1 and --seeds must name a seed")
    if cfg.decisions < 0:
        raise UserError(f"--decisions must be >= 0 (got {cfg.decisions})")
    if cfg.last_k < 1:
        raise UserError(f"--last-k must be at least 1 (got {cfg.last_k})")
    if cfg.workers < 1 or cfg.threads < 0:
        raise UserError("--workers must be at least 1 and --threads at least 0")
    if any(p <= 0 for p in cfg.plan_dt):
        raise UserError("every --plan-dt must be positive")
    if cfg.paper_previous_frame != "metaworld" and cfg.protocol != "tawm-paper":
        raise UserError("--paper-previous-frame applies to --protocol tawm-paper (ours always observes the frame "
                        "one control period earlier): drop it or add --protocol tawm-paper")
    if not cfg.controllers:
        raise UserError("--controllers is empty: name at least one of mppi policy expert random")
    cfg.mppi.check()
    check_writable(cfg.out, "--out")
    if cfg.scheduler:  # before --overwrite deletes anything
        check_scheduler(cfg.scheduler)
    if not cfg.scheduler:  # a Dask cluster's workers may have devices this machine lacks
        from tawm_models.device import resolve_device

        resolve_device(cfg.device)


def _physics_dt(cfg, models: list[ModelEntry]) -> float:
    if cfg.physics_dt is not None:
        h = cfg.physics_dt
    else:
        found = sorted({m.physics_dt for m in models})
        if len(found) > 1:
            raise UserError(f"the models were recorded at different h ({', '.join(map(format_ms, found))}): pass --physics-dt")
        h = found[0] if found else DEFAULT_PHYSICS_DT
    if not MIN_PHYSICS_DT - 1e-12 <= h <= MAX_PHYSICS_DT + 1e-12:
        raise UserError(f"--physics-dt {format_ms(h)} is out of range: use a value in [0.5ms, 2.5ms]")
    return h


def _check_grid(cfg, grid: list[float], h: float) -> None:
    if not grid:
        raise UserError("--dt-grid is empty")
    for dt in grid:
        if cfg.protocol == "tawm-paper":
            if dt < 1e-5 or abs(round(dt * 1e5) - dt * 1e5) > 1e-6:
                raise UserError(f"paper Δt {format_ms(dt)} must be a positive multiple of 0.01ms (the authors' rounding)")
        else:
            steps_of(dt, h, "control period")
            if dt > episode_duration(cfg, dt) + 1e-12:
                raise UserError(f"control period {format_ms(dt)} is longer than --episode-length {format_ms(cfg.episode_length)}")


def _tasks(cfg, models: list[ModelEntry]) -> list[str]:
    tasks = [check_task(t) for t in cfg.tasks] or sorted({m.task for m in models}) or [DEFAULT_TASK]
    for m in models:
        if m.task not in tasks:
            raise UserError(f"model {m.path} was trained on {m.task}, which is not among --tasks ({', '.join(tasks)})")
    return tasks


def _model_specs(m: ModelEntry, cfg, control_dt: float, plan: Plan) -> list[tuple[ControllerSpec, ControllerSpec | None]]:
    """(spec, spec it aliases or None) of a model's controllers at one control period."""
    if m.value:
        return paired_specs(m, cfg, control_dt, plan)
    out: list[tuple[ControllerSpec, ControllerSpec | None]] = []
    path = str(m.path)
    if "policy" in cfg.controllers:
        out.append((ControllerSpec("policy", m.label, path, "time-aware" if m.time_aware else ""), None))
    if "mppi" not in cfg.controllers:
        return out
    if m.time_aware:
        out.append((ControllerSpec("mppi", m.label, path, "time-aware"), None))
        for pd in cfg.plan_dt:
            if abs(pd - control_dt) > 1e-12:
                out.append((ControllerSpec("mppi", m.label, path, "time-aware", pd), None))
        return out
    direct = ControllerSpec("mppi", m.label, path, "direct")
    rule = getattr(cfg, "adjust", "round")
    adjusted = fixed_modes(control_dt, m.train_dt, rule)[-1]  # at Δt_train: the model's own, once
    for mode in cfg.fixed_modes:
        spec = replace(direct, mode=mode, adjust="" if mode == "direct" or rule == "round" else rule)
        key = f"{spec.label}|{control_dt * 1e3:.6g}"
        if mode == "adjusted" and adjusted.applications == 1 and "direct" in cfg.fixed_modes:
            out.append((spec, direct))
            plan.notes[key] = "one application per step: the direct mode's episodes"
            continue
        if mode == "adjusted" and not adjusted.exact:
            plan.notes[key] = (f"Δt is not a multiple of train Δt {format_ms(m.train_dt)}: "
                               f"{adjusted.applications} applications")
        out.append((spec, None))
    return out


def episode_duration(cfg, control_dt: float) -> float:
    """An episode's simulated seconds under protocol ours: --episode-length, or --decisions periods
    when they last longer."""
    return max(cfg.episode_length, cfg.decisions * control_dt)


def plan_cells(cfg) -> Plan:
    """Every cell of the run, after checking every argument (UserError on bad input)."""
    _check_numbers(cfg)
    models = [read_model(a) for a in cfg.models]
    check_paired_args(cfg)
    if cfg.mts3:
        value = read_model(cfg.mts3_value)
        check_paired_value(cfg, value)
        models += [read_paired(*parse_model(a), value, ModelEntry) for a in cfg.mts3]
    shas = [m.sha256 for m in models]
    if len(set(shas)) < len(shas):
        raise UserError("the same checkpoint is given twice in --models")
    h = _physics_dt(cfg, models)
    grid = parse_grid(cfg.dt_grid)
    _check_grid(cfg, grid, h)
    tasks = _tasks(cfg, models)
    plan = Plan([], models, h)
    for task in tasks:
        for dt in grid:
            control_dt = 10.0 * dt if cfg.protocol == "tawm-paper" else dt
            for seed in cfg.seeds:
                base = Cell(ControllerSpec("expert"), task, cfg.protocol, dt, seed, cfg.episodes, h,
                            episode_duration(cfg, control_dt), cfg.paper_steps, cfg.mppi, device=cfg.device, threads=cfg.threads,
                            previous_frame=cfg.paper_previous_frame)
                plan.cells += [replace(base, controller=ControllerSpec(k)) for k in ("expert", "random")
                               if k in cfg.controllers]
                for m in (m for m in models if m.task == task):
                    for spec, alias_of in _model_specs(m, cfg, control_dt, plan):
                        cell = replace(base, controller=spec, checkpoint_sha256=m.sha256)
                        if m.value:
                            cell = paired_cell(cell, m, cfg)
                        if alias_of is None:
                            plan.cells.append(cell)
                        else:
                            plan.aliases.append((cell, replace(cell, controller=alias_of)))
    if not plan.cells:
        raise UserError("nothing to run: --controllers mppi/policy need --models")
    return plan
