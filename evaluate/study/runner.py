"""Checks a study's inputs (nothing written on bad input), runs its unfinished cells on the shared
executor (tawm_data.common.executors), keeps a done marker per cell keyed by its digest, and writes the
report from whatever finished."""

from __future__ import annotations

import fnmatch
import json
import os
import time
from concurrent.futures import FIRST_COMPLETED, Future, wait
from pathlib import Path

from tqdm import tqdm

from evaluate.study.cells import FINISHED, STUDY_VERSION, Cell, parse, plan, run_cell
from evaluate.study.config import StudyConfig
from evaluate.study.profiles import Profile, get_profile
from evaluate.study.record import (
    forget_inside,
    in_order_of_need,
    kept_values,
    not_reached,
    read_record,
    reproduced,
    restore,
    revive,
    write_record,
)
from tawm_data.common.errors import UserError
from tawm_data.common.executors import check_scheduler

TERMINAL = (*FINISHED, "failed", "skipped", "unavailable")


# -- checks (write nothing) ----------------------------------------------------------------------
def check_out(out: Path, profile: Profile) -> None:
    """A results folder is this study's (same version and profile), empty, or absent."""
    stamp = out / "study.json"
    if stamp.exists():
        info = json.loads(stamp.read_text())
        if info.get("study_version") != STUDY_VERSION or info.get("profile") != profile.name:
            raise UserError(f"{out} was written by study version {info.get('study_version')} (profile "
                            f"{info.get('profile')}), not version {STUDY_VERSION} (profile {profile.name}): "
                            "pass another --out or delete that folder")
    elif out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UserError(f"{out} exists and is not a study results folder: pass another --out or delete it")


def check_stores(cells: list[Cell], done: set[str], profile: Profile) -> None:
    """Every store still to record can be recorded (valid arguments, writable folder)."""
    from tawm_data.collect import validate

    for c in cells:
        if c.stage != "collect" or c.name in done:
            continue
        try:
            validate(parse("collect", [*c.argv, *c.runtime]))
        except (UserError, ValueError) as err:
            state = "cannot be finished" if Path(c.out).exists() else "is missing and cannot be recorded"
            raise UserError(f"profile {profile.name}: store {c.out} {state}: {err}") from None


def available(c: Cell) -> bool:
    """A cell whose stage does not (yet) accept its arguments is not available; only cells that
    name what they require are checked, so a plain bad argument fails as its cell, reported."""
    if not c.requires:
        return True
    try:
        parse(c.stage, list(c.argv))
    except ValueError:
        return False
    return True


# -- markers -------------------------------------------------------------------------------------
def read_markers(cells_dir: Path, cells: list[Cell]) -> dict[str, dict]:
    out = {}
    for c in cells:
        path = cells_dir / c.marker
        if path.exists():
            out[c.name] = json.loads(path.read_text())
    return out


def write_marker(cells_dir: Path, cell: Cell, result: dict, cfg: StudyConfig, extra: dict | None = None) -> dict:
    # workers/threads: a cell's wall time means little without how many ran beside it and on how many threads
    record = {"name": cell.name, "stage": cell.stage, "argv": list(cell.argv), "digest": cell.digest,
              "status": "done" if result["ok"] else "failed", "wall_s": round(result["wall_s"], 3),
              "workers": cfg.workers, "threads": cfg.threads,
              "error": result["error"], "log": result["log"], "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    record.update(extra or {})
    tmp = cells_dir / (cell.marker + ".tmp")
    tmp.write_text(json.dumps(record, indent=1))
    os.replace(tmp, cells_dir / cell.marker)  # atomic: a kill never leaves a half marker
    return record


# -- execution -----------------------------------------------------------------------------------
def _args(cell: Cell, cfg: StudyConfig) -> list[str]:
    fill = {"{device}": cfg.device, "{threads}": str(cfg.threads)}
    return [*cell.argv, *(fill.get(a, a) for a in cell.runtime)]


def execute(cells: list[Cell], cfg: StudyConfig, cells_dir: Path, status: dict[str, dict],
            wanted: set[str] | None = None) -> int:
    """Run every cell whose status is not terminal once its dependencies are done; returns how
    many ran. A failed cell's dependents are skipped with the failed cells named; past
    ``cfg.stop_after`` nothing more starts and what did not run is marked ``not run``, as is every
    cell outside ``wanted`` (``--only``; None: every cell)."""
    from tawm_data.common.executors import executor

    todo = in_order_of_need(still_to_run(cells, status), status)
    if wanted is not None:
        for c in [c for c in todo if c.name not in wanted]:
            status[c.name] = not_reached(c, status, f"outside --only {' '.join(cfg.only)}")
            todo.remove(c)
    # No more in flight than there are workers: a process pool moves a queued cell into its call
    # queue at once, where cancel() cannot take it back, so a deeper window let every queued cell
    # (each up to a half-hour train) start after --stop-after.
    # A recorded cell run again must give the recorded values: read them before a rerun replaces them
    # (a training run replaces its selection's files too).
    before = {c.name: kept_values(status[c.name]["restored"], cfg.out_path()) for c in todo
              if "restored" in status[c.name]}
    window = max(cfg.workers, 1)
    ran, start, stopped = 0, time.perf_counter(), False

    def past() -> bool:
        return cfg.stop_after is not None and time.perf_counter() - start >= cfg.stop_after

    with executor(cfg.scheduler, cfg.workers) as pool, \
            tqdm(total=len(todo), unit="cell", desc=f"study {cfg.profile}", disable=not cfg.progress) as bar:
        pending: dict[Future, Cell] = {}
        while todo or pending:
            if not stopped and past():
                stopped = True
                for fut in [f for f in pending if f.cancel()]:  # queued, not started: give it back
                    todo.append(pending.pop(fut))
            for c in [] if stopped else list(todo):
                blocked = [d for d in c.deps if status[d]["status"] in ("failed", "skipped", "unavailable")]
                if blocked:
                    status[c.name] = {"status": "skipped", "error": "needs " + ", ".join(blocked)}
                    todo.remove(c)
                    bar.update(1)
                elif len(pending) < window and all(status[d]["status"] in FINISHED for d in c.deps):
                    if past():  # the in-process executor runs a cell inside submit
                        break
                    todo.remove(c)
                    pending[pool.submit(run_cell, c.stage, _args(c, cfg), cfg.threads)] = c
            if not pending:
                if stopped:
                    break
                continue
            finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
            for fut in finished:
                cell = pending.pop(fut)
                result = fut.result()
                checked = ({"reproduced": reproduced(before[cell.name], cell.stage, cfg.out_path())}
                           if cell.name in before and result["ok"] else None)
                status[cell.name] = write_marker(cells_dir, cell, result, cfg, checked)
                forget_inside(cells_dir, cell, status)
                ran += 1
                bar.update(1)
                bar.set_postfix_str(f"{cell.name} {status[cell.name]['status']}")
    for c in todo:
        status[c.name] = not_reached(c, status, f"--stop-after {cfg.stop_after:g}s reached; rerun to continue")
    return ran


def selected(cells: list[Cell], patterns: tuple[str, ...]) -> set[str]:
    """Names of the cells matching any glob in ``patterns`` and every cell they need."""
    deps = {c.name: c.deps for c in cells}
    wanted = {c.name for c in cells if any(fnmatch.fnmatchcase(c.name, p) for p in patterns)}
    if not wanted:
        raise UserError(f"--only {' '.join(patterns)} matches no cell: --list prints every cell's name")
    stack = list(wanted)
    while stack:
        for d in deps[stack.pop()]:
            if d not in wanted:
                wanted.add(d)
                stack.append(d)
    return wanted


def listing(cells: list[Cell], status: dict[str, dict]) -> str:
    """``--list``: the cells that will not run (finished, unavailable) in plan order, then those to
    run numbered in the order they would start; a restored cell whose left-out outputs are
    recomputed says ``recompute`` and runs where the first cell needing it would; a finished cell
    whose input is made again says ``stale``."""
    todo = in_order_of_need(still_to_run(cells, status), status)
    rest = [c for c in cells if status[c.name]["status"] in TERMINAL]

    def line(c: Cell, state: str, start: str = "") -> str:
        return f"{state:<12} {start:>5} {c.name}  [{c.stage} {' '.join(c.argv)}]"

    lines = [line(c, status[c.name]["status"]) for c in rest]
    def state(c: Cell) -> str:
        return "recompute" if status[c.name].get("revived") else "stale" if status[c.name].get("stale") else "todo"

    lines += [line(c, state(c), f"#{i}") for i, c in enumerate(todo, 1)]
    return "\n".join(lines)


def still_to_run(cells: list[Cell], status: dict[str, dict]) -> list[Cell]:
    return [c for c in cells if status[c.name]["status"] not in TERMINAL]


def _kind(c: Cell) -> tuple:
    f = c.facts
    return c.stage, f.get("protocol", ""), f.get("role") == "reference", not f.get("final", True)


def remaining(cells: list[Cell], status: dict[str, dict], workers: int) -> str:
    """How much is left, priced at the median cell time of the finished cells of the same kind
    (stage, protocol, reference or curve point) and variant; a variant with no finished cell of
    that kind is priced at the kind's median over every variant, and the text says how many were
    (a larger model, e.g. the authors' preset 5, costs more): an estimate, said to be one."""
    import statistics

    walls: dict[tuple, list[float]] = {}
    for c in cells:
        if status[c.name]["status"] in FINISHED and status[c.name].get("wall_s"):
            for key in (_kind(c), (*_kind(c), c.facts.get("variant"))):
                walls.setdefault(key, []).append(status[c.name]["wall_s"])
    todo = still_to_run(cells, status)
    own, alike, alike_variants = [], [], set()
    by_variant: dict[str, float] = {}
    for c in todo:
        variant = str(c.facts.get("variant") or c.stage)  # a store has no variant: priced as its stage
        if (key := (*_kind(c), c.facts.get("variant"))) in walls:
            price = statistics.median(walls[key])
            own.append(price)
        elif _kind(c) in walls:
            price = statistics.median(walls[_kind(c)])
            alike.append(price)
            alike_variants.add(variant)
        else:
            continue
        by_variant[variant] = by_variant.get(variant, 0.0) + price
    unpriced = len(todo) - len(own) - len(alike)
    if todo and unpriced == len(todo):
        return (f"{len(todo)} cell(s) to run: none priced, no cell of their kinds (stage, protocol, reference, "
                "curve point) has finished in this folder yet")
    hours = (sum(own) + sum(alike)) / 3600
    text = (f"{len(todo)} cell(s) to run: about {hours:.1f} h of cell time, {hours / workers:.1f} h wall with "
            f"--workers {workers}, at the median time of the finished cells of each kind (stage, protocol, reference, "
            f"curve point) and variant")
    if alike:
        text += (f"; {len(alike)} of variants with none of their kind finished ({', '.join(sorted(alike_variants))}) at "
                 "their kind's median over every variant (a larger model costs more)")
    text += f"; {unpriced} of kinds not finished yet are not in it" if unpriced else ""
    parts = sorted(by_variant.items(), key=lambda kv: -kv[1])
    if parts:
        text += "\nby variant (h of cell time): " + ", ".join(f"{v} {s / 3600:.1f}" for v, s in parts)
    return text


def initial_status(cells: list[Cell], markers: dict[str, dict]) -> dict[str, dict]:
    """Each cell's state before running: reused (a done marker of the same digest, every input
    reused too), unavailable, or todo. A cell's digest covers its own arguments only, so one whose
    input will be made again (a store recorded to another recipe) is stale and runs again, as make
    would: its marker alone would reuse a model trained on the old store. ``cells`` in plan order."""
    status = {}
    for c in cells:
        m = markers.get(c.name)
        done = bool(m) and m["status"] == "done" and m["digest"] == c.digest
        stale = [d for d in c.deps if status[d]["status"] not in ("reused", "unavailable")]
        if done and stale:
            status[c.name] = {"status": "todo", "stale": stale}
        elif done:
            status[c.name] = {**m, "status": "reused"}
        elif not available(c) or any(status[d]["status"] == "unavailable" for d in c.deps):
            status[c.name] = {"status": "unavailable", "error": f"not there yet: needs {c.requires}"}
        else:
            status[c.name] = {"status": "todo"}
    return status


def run(cfg: StudyConfig, profile: Profile | None = None) -> dict:
    """Check, run and report a study; returns the report's paths and the cells' statuses."""
    profile = profile or get_profile(cfg.profile)
    if cfg.workers < 1 or cfg.threads < 0:
        raise UserError("--workers must be at least 1 and --threads at least 0")
    out, data = cfg.out_path(), cfg.data_path()
    check_out(out, profile)
    cells = plan(profile, out, data)
    restored = read_record(cfg.restore, out, data, profile) if cfg.restore is not None else {}
    status = initial_status(cells, {**restored, **read_markers(out / "cells", cells)})
    revive(cells, status)
    wanted = selected(cells, cfg.only) if cfg.only else None  # checked before anything is written
    if wanted is not None:  # a run retrained for a wanted cell replaces its folder: what lay inside runs again
        wanted |= {n for n, s in status.items() if s.get("inside") in wanted}
    shown = cells if wanted is None else [c for c in cells if c.name in wanted or status[c.name]["status"] in FINISHED]
    if cfg.list:
        print(listing(shown, status))
        print(remaining(shown, status, cfg.workers))
        return {"status": status, "executed": 0}
    if not cfg.scheduler:
        from tawm_models.device import resolve_device

        resolve_device(cfg.device)
    if cfg.scheduler:
        check_scheduler(cfg.scheduler)
    check_stores(cells, {n for n, s in status.items() if s["status"] == "reused"}, profile)

    (out / "cells").mkdir(parents=True, exist_ok=True)
    restore(cfg.restore, out, restored)
    (out / "study.json").write_text(json.dumps({"study_version": STUDY_VERSION, "profile": profile.name}) + "\n")
    start = time.perf_counter()
    executed = execute(cells, cfg, out / "cells", status, wanted)
    from evaluate.study.report import write_report

    paths = write_report(out, profile, cells, status, cfg, wall_s=time.perf_counter() - start)
    if cfg.publish is not None:
        from evaluate.study.report import publish

        paths["published"] = publish(out, cfg.publish)
        paths["record"] = write_record(out, data, profile, cells, status, cfg.publish / "results" / "record")
    return {**paths, "status": status, "executed": executed}
