"""A cell is one stage called with one argument list; :func:`plan` lays out a profile's cells.

A cell's identity is its stage and its arguments (``argv``); runtime arguments (device, threads,
progress bars, replacing a half-written run) are added when it runs and are not part of its
digest, so a study resumed on another machine reuses every finished cell.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import io
import json
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from evaluate.study.profiles import Profile, Variant
from tawm_models.checkpoint import checkpoint_name
from tawm_models.config import TrainConfig

STUDY_VERSION = 5
"""Bumped when a cell's meaning or the output layout changes: older results folders are refused
(2: the closed loop plans with the checkpoint a select cell chose on validation seeds; 3: the
trainer's default consistency loss changed, weight 20 -> 1000 per unit of time, which a training
cell's command line does not show; 4: the trainer's default adds the frame loss,
--learner.frame-coef 0.1, likewise unseen in the command line; 5: its default weight 0.1 -> 1)."""
STAGES = ("collect", "spectral", "train", "prediction_error", "select", "closed_loop")


@dataclass(frozen=True)
class Cell:
    name: str
    """Unique, path-like: train/tawm-euler/lever-pull-v3/seed0."""
    stage: str
    argv: tuple[str, ...]
    """The stage's command-line arguments: the cell's identity."""
    runtime: tuple[str, ...] = ()
    """Arguments added when it runs that do not change its result."""
    deps: tuple[str, ...] = ()
    """Names of the cells whose outputs it reads."""
    requires: str = ""
    """Set when an argument may not exist yet (profiles.Variant.requires)."""
    out: str = ""
    """Its output folder (or store)."""
    facts: dict = field(default_factory=dict, compare=False, hash=False)
    """variant, role, task, seed, protocol, update: what the report groups by."""

    @property
    def digest(self) -> str:
        key = json.dumps({"stage": self.stage, "argv": list(self.argv), "study_version": STUDY_VERSION})
        return hashlib.sha256(key.encode()).hexdigest()[:16]

    @property
    def marker(self) -> str:
        return marker_file(self.name)


FINISHED = ("done", "reused")
"""Statuses of a cell whose outputs are there: run by this invocation, or by an earlier one."""


def marker_file(name: str) -> str:
    """The file name of a cell's done marker in ``<out>/cells`` (also a study record's)."""
    return name.replace("/", "__") + ".json"


def config_class(stage: str):
    if stage == "collect":
        from tawm_data.collect import CollectConfig as cls
    elif stage == "spectral":
        from evaluate.spectral.config import SpectralConfig as cls
    elif stage == "train":
        from tawm_models.config import TrainConfig as cls
    elif stage == "prediction_error":
        from evaluate.prediction_error.cli import PredictionErrorConfig as cls
    elif stage == "select":
        from evaluate.closed_loop.select import SelectConfig as cls
    elif stage == "closed_loop":
        from evaluate.closed_loop.cli import ClosedLoopConfig as cls
    else:
        raise ValueError(f"unknown stage {stage!r}")
    return cls


def parse(stage: str, args: list[str]):
    """The stage's config from ``args`` as its CLI parses them; ValueError with tyro's message."""
    import tyro

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            return tyro.cli(config_class(stage), args=args)
    except SystemExit:
        raise ValueError(_last_lines(err.getvalue())) from None


def _last_lines(text: str, n: int = 6) -> str:
    lines = [ln.strip(" │╭╮╰╯─┃━┏┓┗┛") for ln in text.splitlines()]
    return " / ".join([ln for ln in lines if ln][-n:])


def _call(stage: str, cfg) -> None:
    if stage == "collect":
        from tawm_data.collect import collect

        collect(cfg)
    elif stage == "spectral":
        from evaluate.spectral.cli import run

        run(cfg)
    elif stage == "train":
        from tawm_models.train import train

        train(cfg)
    elif stage == "prediction_error":
        from evaluate.prediction_error.cli import evaluate, write_outputs

        write_outputs(evaluate(cfg), cfg)
    elif stage == "select":
        from evaluate.closed_loop.select import select

        select(cfg)
    else:
        from evaluate.closed_loop.cli import run

        run(cfg)


def run_cell(stage: str, args: list[str], threads: int) -> dict:
    """Run one stage in this process (a worker's entry point): {'ok', 'wall_s', 'error', 'log'}.

    Any failure is returned, not raised, so one cell's error never stops the others and needs no
    pickling of exception types across processes."""
    start = time.perf_counter()
    log = io.StringIO()
    try:
        if threads > 0:
            import torch

            torch.set_num_threads(threads)
        cfg = parse(stage, args)
        with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
            _call(stage, cfg)
        return {"ok": True, "wall_s": time.perf_counter() - start, "error": "", "log": log.getvalue()[-4000:]}
    except (Exception, SystemExit) as exc:
        message = f"{type(exc).__name__}: {exc}".strip()
        return {"ok": False, "wall_s": time.perf_counter() - start, "error": message.splitlines()[0][:500],
                "log": (log.getvalue()[-3000:] + "\n" + traceback.format_exc()[-3000:]).strip()}


# -- the plan ------------------------------------------------------------------------------------
def plan(profile: Profile, out: Path, data: Path) -> list[Cell]:
    """Every cell of the profile, dependencies first, in the order they are started: the stores and
    references of every task; then the comparison every question needs (``profile.first``: the
    time-aware model and the 25 ms baseline) for every seed; then the other variants, seed by seed —
    each part variant by variant (the profile's order), task by task, a long-hold store just before
    its first variant. A study stopped part-way (or carried over sessions by its record) answers the
    three questions over seeds first, then widens to the other variants."""
    cells: list[Cell] = []
    stores: dict[tuple[str, str], Cell] = {}
    for task in profile.tasks:
        store = data / f"{task}.zarr"
        collect = Cell(f"collect/{task}", "collect", ("--task", task, "--out", str(store), *profile.collect_args),
                       runtime=("--resume", "--workers", "1"), out=str(store), facts={"task": task})
        cells.append(collect)
        stores[task, "main"] = collect
        cells += _baselines(profile, out, task, collect)
    first = [v for v in profile.variants if v.name in profile.first]
    rest = [v for v in profile.variants if v.name not in profile.first]
    for group in (first, rest):
        for seed in profile.seeds:
            for v in (v for v in group if seed in (v.seeds or profile.seeds)):
                for task in profile.tasks:
                    if v.model_from:  # plans with another variant's run: closed loops only
                        cells += _reused_model_cells(profile, out, v, task, seed)
                        continue
                    for name in dict.fromkeys((v.store, v.scored_on or v.store)):
                        if (task, name) not in stores:  # a further store, planned just before its first use
                            stores[task, name] = _store_cell(profile, data, task, name)
                            cells.append(stores[task, name])
                    cells += _variant_cells(profile, out, v, task, seed, stores[task, v.store],
                                            stores[task, v.scored_on or v.store])
    return cells


def _store_cell(profile: Profile, data: Path, task: str, name: str) -> Cell:
    if name not in profile.stores:
        raise ValueError(f"profile {profile.name} names no store {name!r}")
    path = data / f"{task}-{name}.zarr"
    return Cell(f"collect/{task}/{name}", "collect", ("--task", task, "--out", str(path), *profile.stores[name]),
                runtime=("--resume", "--workers", "1"), out=str(path), facts={"task": task})


def _baselines(profile: Profile, out: Path, task: str, collect: Cell) -> list[Cell]:
    """References (prediction) and expert/random (control): no training needed."""
    pe_out = out / "prediction_error" / task / "references"
    # The trainer's split, which every model cell scores (a checkpoint carries it): the same test
    # episodes and training-split scale for references and models.
    split = ("--split", *(str(f) for f in TrainConfig.split_fractions), "--split-seed", str(TrainConfig.split_seed))
    cells = [Cell(f"prediction_error/references/{task}", "prediction_error",
                  ("--store", collect.out, *profile.pe_args, *split, "--out", str(pe_out)), deps=(collect.name,),
                  out=str(pe_out), facts={"task": task, "variant": "references", "role": "reference"})]
    if profile.spectral_args:  # how fast the store's dynamics are: the Δt_max the spectrum recommends
        spec_out = out / "spectral" / task
        cells.append(Cell(f"spectral/{task}", "spectral", ("--store", collect.out, *profile.spectral_args,
                                                           "--out", str(spec_out)),
                          deps=(collect.name,), out=str(spec_out), facts={"task": task, "role": "reference"}))
    for protocol, args in profile.closed_loop_args.items():
        cl_out = out / "closed_loop" / protocol / task / "references"
        cells.append(Cell(f"closed_loop/{protocol}/references/{task}", "closed_loop",
                          ("--tasks", task, "--protocol", protocol, "--controllers", "expert", "random", *args,
                           "--out", str(cl_out)), runtime=("--no-progress",), out=str(cl_out),
                          facts={"task": task, "variant": "references", "role": "reference", "protocol": protocol}))
    return cells


def checkpoints(profile: Profile, v: Variant) -> tuple[int, list[int]]:
    """(final update, the earlier checkpoints' updates) of the variant's runs."""
    return _checkpoints((*profile.train_args, *v.train_args), profile.train_args)


@functools.lru_cache(maxsize=256)  # parsing is ~0.1 s and a plan asks once per task and seed
def _checkpoints(args: tuple[str, ...], common: tuple[str, ...]) -> tuple[int, list[int]]:
    try:
        cfg = parse("train", list(args))
    except ValueError:  # not parseable yet (requires): its cells are reported as not available
        cfg = parse("train", list(common))
    final = cfg.updates
    return final, [u for u in range(cfg.checkpoint_every, final, cfg.checkpoint_every)]


def _variant_cells(profile: Profile, out: Path, v: Variant, task: str, seed: int, collect: Cell,
                   scored: Cell) -> list[Cell]:
    store = collect.out
    run_dir = out / "runs" / f"{v.name}-{task}-seed{seed}"
    facts = {"variant": v.name, "role": v.role, "task": task, "seed": seed, "train_dt_ms": v.train_dt_ms}
    train = Cell(f"train/{v.name}/{task}/seed{seed}", "train",
                 ("--store", str(store), "--seed", str(seed), *profile.train_args, *v.train_args, "--out", str(run_dir)),
                 runtime=("--overwrite", "--no-progress", "--device", "{device}", "--threads", "{threads}"),
                 deps=(collect.name,), requires=v.requires, out=str(run_dir), facts=facts)
    final, earlier = checkpoints(profile, v)
    cells = [train]
    best = run_dir / "checkpoints" / "best.pt"  # the trainer's pick by held-out loss (docs/design.md §6)
    value = next((x for x in profile.variants if x.name == v.value_from), None)
    if v.value_from and value is None:  # the run it plans with is not in this profile: no closed loop
        v = dataclasses.replace(v, closed_loop=False)
    chosen, deps = _controller(profile, out, v, task, seed, final)
    if v.closed_loop and profile.select_args and not v.value_from:  # its policy prior is its value run's
        cells.append(Cell(f"select/{v.name}/{task}/seed{seed}", "select", ("--run", str(run_dir), *profile.select_args),
                          runtime=("--no-progress", "--threads", "{threads}"), deps=(train.name,), requires=v.requires,
                          out=str(run_dir / "selection"), facts=facts))
    planner = ("--models", f"{v.name}={chosen}")
    if value is not None:  # its dynamics planning with the value run's reward, value and policy
        value_ckpt, value_deps = _controller(profile, out, value, task, seed, checkpoints(profile, value)[0])
        planner = ("--mts3", f"{v.name}={best}", "--mts3-value", str(value_ckpt))
        deps = (train.name, *value_deps)
    nan = float("nan")  # a chosen checkpoint's update is not known when the cell is planned
    grid = ("--dt-grid", *v.pe_grid) if v.pe_grid else ()
    other = ("--allow-other-store",) if scored is not collect else ()
    pe_args = (*profile.pe_args, *grid, *other)
    cells.append(_prediction(profile, out, v, task, seed, scored, train, best, pe_args, "", facts, nan))
    if v.closed_loop:
        keep = profile.paper_protocol_variants
        for protocol, args in profile.closed_loop_args.items():
            if protocol == "ours" or keep is None or v.name in keep:
                cells.append(_closed_loop(profile, out, v, task, seed, protocol, args, planner, deps, "", facts, nan))
    for update in [*earlier, final] if v.curve else []:  # learning curves: every checkpoint
        ckpt, tag = run_dir / "checkpoints" / checkpoint_name(update), f"/update{update}"
        cells.append(_prediction(profile, out, v, task, seed, scored, train, ckpt, (*profile.curve_pe_args, *other),
                                 tag, facts, update))
        if v.closed_loop:
            cells.append(_closed_loop(profile, out, v, task, seed, "ours", profile.curve_closed_loop_args,
                                      ("--models", f"{v.name}={ckpt}"), (train.name,), tag, facts, update))
    return cells


def _reused_model_cells(profile: Profile, out: Path, v: Variant, task: str, seed: int) -> list[Cell]:
    source = next((x for x in profile.variants if x.name == v.model_from), None)
    if source is None:
        raise ValueError(f"variant {v.name} plans with {v.model_from!r}, which profile {profile.name} lacks")
    chosen, deps = _controller(profile, out, source, task, seed, checkpoints(profile, source)[0])
    facts = {"variant": v.name, "role": v.role, "task": task, "seed": seed, "train_dt_ms": source.train_dt_ms}
    keep = profile.paper_protocol_variants
    return [_closed_loop(profile, out, v, task, seed, protocol, args, ("--models", f"{v.name}={chosen}"), deps, "",
                         facts, float("nan"))
            for protocol, args in profile.closed_loop_args.items()
            if protocol == "ours" or keep is None or v.name in keep]


def _prediction(profile: Profile, out: Path, v: Variant, task: str, seed: int, scored: Cell, train: Cell, ckpt: Path,
                args: tuple[str, ...], tag: str, facts: dict, update: float) -> Cell:
    """Held-out prediction error of one checkpoint (``tag`` empty: the run's answer; else a curve point)."""
    where = out / ("curves/prediction_error" if tag else "prediction_error") / task / f"{v.name}-seed{seed}{tag.replace('/', '-')}"
    return Cell(f"prediction_error/{v.name}/{task}/seed{seed}{tag}", "prediction_error",
                ("--store", scored.out, "--models", str(ckpt), "--references", *args, "--out", str(where)),
                runtime=("--device", "{device}"), deps=(train.name, *(() if scored.name in train.deps else (scored.name,))),
                requires=v.requires, out=str(where),
                facts={**facts, "update": update, "final": not tag})


def _closed_loop(profile: Profile, out: Path, v: Variant, task: str, seed: int, protocol: str, args: tuple[str, ...],
                 models: tuple[str, ...], deps: tuple[str, ...], tag: str, facts: dict, update: float) -> Cell:
    """MPPI in the closed loop with ``models`` (``tag`` empty: the run's answer; else a curve point)."""
    if protocol == "ours" and v.closed_loop_grid and not tag:
        args = overridden(args, ("--dt-grid", *v.closed_loop_grid))
    if not tag:
        args = overridden(args, v.ours_args if protocol == "ours" else v.paper_args)
    where = out / ("curves/closed_loop" if tag else "closed_loop") / protocol / task / f"{v.name}-seed{seed}{tag.replace('/', '-')}"
    return Cell(f"closed_loop/{protocol}/{v.name}/{task}/seed{seed}{tag}", "closed_loop",
                (*models, "--tasks", task, "--protocol", protocol, "--controllers", "mppi", *args, "--out", str(where)),
                runtime=("--no-progress", "--device", "{device}", "--threads", "{threads}"), deps=deps,
                requires=v.requires, out=str(where), facts={**facts, "update": update, "final": not tag, "protocol": protocol})


def _flag_key(token: str) -> str:
    """A flag's name with tyro's boolean negation removed (--a.no-b and --a.b set the same field)."""
    head, _, last = token.rpartition(".")
    last = last.removeprefix("--").removeprefix("no-")
    return f"{head}.{last}" if head else last


def _by_flag(args: tuple[str, ...]) -> list[tuple[str, tuple[str, ...]]]:
    groups: list[tuple[str, tuple[str, ...]]] = []
    for token in args:
        if token.startswith("--") or not groups:
            groups.append((token, ()))
        else:
            groups[-1] = (groups[-1][0], (*groups[-1][1], token))
    return groups


def overridden(args: tuple[str, ...], overrides: tuple[str, ...]) -> tuple[str, ...]:
    """``args`` then ``overrides``, each flag the overrides set dropped from ``args``: one value per
    flag on the command line (the parser would take the last anyway)."""
    replaced = {_flag_key(flag) for flag, _ in _by_flag(overrides)}
    kept = [(flag, values) for flag, values in _by_flag(args) if _flag_key(flag) not in replaced]
    return (*(t for flag, values in kept for t in (flag, *values)), *overrides)


def _controller(profile: Profile, out: Path, v: Variant, task: str, seed: int, final: int) -> tuple[Path, tuple[str, ...]]:
    """The checkpoint the variant's closed loop plans with and the cells that make it: the one its
    select cell chose (profile.select_args), or the final one."""
    ckpts = out / "runs" / f"{v.name}-{task}-seed{seed}" / "checkpoints"
    train = f"train/{v.name}/{task}/seed{seed}"
    if profile.select_args and not v.value_from:
        from evaluate.closed_loop.select import LINK

        return ckpts / LINK, (train, f"select/{v.name}/{task}/seed{seed}")
    return ckpts / checkpoint_name(final), (train,)
