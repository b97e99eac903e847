"""A study's record: the finished cells' markers and the light outputs the report reads (tables,
metrics, selections), without checkpoints, stores or figures, so it is small enough to commit:
``record.json`` names every cell and what it kept and left out; the markers and kept files are
packed into one deterministic ``.tar.xz`` per part (``cells``, and each top folder of the results).

``--publish DIR`` writes it to ``DIR/results/record``; ``--restore`` puts it back into a results
folder, so a fresh clone's study continues the committed one instead of starting from nothing.
What a record leaves out is listed per cell; a restored cell whose left-out files are missing is
*light*: it counts as finished for the report, and is run again (deterministically: same seed,
same arguments) only when a cell still to run needs its outputs (:func:`revive`).
"""

from __future__ import annotations

import io
import json
import math
import shutil
import tarfile
from pathlib import Path

import pandas as pd

from evaluate.study.cells import FINISHED, STUDY_VERSION, Cell, marker_file
from evaluate.study.profiles import Profile
from tawm_data.common.errors import UserError

KEEP = ("*.parquet", "metrics.csv", "selection.csv", "config.json", "provenance.json")
"""What a record keeps of a cell's folder: the tables the report reads and what identifies the run.
Left out: checkpoints (the select cell's link among them), stores, figures, csv copies of the
parquet tables, per-episode files."""
MANIFEST = "record.json"
REPRODUCIBLE = {"train": ("metrics.csv", ("wall_s",)), "select": ("selection.csv", ())}
"""Per stage, the kept file a cell run again must write anew to the value, and its columns that may
differ (times); a training run's folder also holds its selection's files, which it does not write."""


def _pack(target: Path, entries: dict[str, bytes]) -> None:
    """``entries`` (name -> bytes) as one ``<part>.tar.xz`` per first path component: sorted, with
    zeroed times and owners, so the same record packs to the same bytes."""
    parts: dict[str, list[str]] = {}
    for name in sorted(entries):
        parts.setdefault(name.split("/", 1)[0] if name.startswith("cells/") else name.split("/", 2)[1], []).append(name)
    for part, names in parts.items():
        with tarfile.open(target / f"{part}.tar.xz", "w:xz", format=tarfile.USTAR_FORMAT) as tar:
            for name in names:
                info = tarfile.TarInfo(name)
                info.size, info.mode, info.mtime = len(entries[name]), 0o644, 0
                tar.addfile(info, io.BytesIO(entries[name]))


def _unpack(record: Path, markers: bool) -> dict[str, bytes]:
    """A record's packed markers (``markers``) or kept files (name -> bytes); a record written
    before packing keeps its ``cells/`` and ``files/`` folders, which are read as they are."""
    folder = "cells" if markers else "files"
    out: dict[str, bytes] = {}
    for archive in sorted(record.glob("*.tar.xz")):
        if (archive.name == "cells.tar.xz") == markers:
            with tarfile.open(archive, "r:xz") as tar:
                for member in tar.getmembers():
                    out[member.name] = tar.extractfile(member).read()
    for f in (record / folder).rglob("*") if (record / folder).is_dir() else ():
        if f.is_file():
            out.setdefault(f.relative_to(record).as_posix(), f.read_bytes())
    return out


def _kept(path: Path) -> bool:
    return path.suffix != ".zarr" and any(path.match(p) for p in KEEP)


def _outputs(cell: Cell) -> list[Path]:
    """Every file a finished cell wrote: its folder's files (a store: the store itself), plus the
    select cell's link, which sits beside the checkpoints, outside its folder."""
    out = Path(cell.out)
    if out.suffix == ".zarr":
        return [out]
    files = sorted(p for p in out.rglob("*") if p.is_file()) if out.is_dir() else []
    if cell.stage == "select":
        from evaluate.closed_loop.select import LINK

        files.append(out.parent / "checkpoints" / LINK)
    return files


def write_record(out: Path, data: Path, profile: Profile, cells: list[Cell], status: dict[str, dict],
                 target: Path) -> Path:
    """The record of every finished cell of ``out`` into ``target`` (replaced): markers, light
    files (paths relative to ``out``) and ``record.json`` naming what each cell left out."""
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    manifest = {"study_version": STUDY_VERSION, "profile": profile.name, "out": str(out), "data": str(data),
                "cells": {}}
    entries: dict[str, bytes] = {}
    for c in cells:
        if status[c.name]["status"] not in FINISHED:
            continue
        marker = json.loads((out / "cells" / c.marker).read_text())
        # A restored cell's files are its record's: what that left out is still left out.
        left = marker.pop("left_out", [])
        for key in ("log", "kept", "restored_from"):  # the log: long, and not read by the report
            marker.pop(key, None)
        entries[f"cells/{c.marker}"] = (json.dumps(marker, indent=1) + "\n").encode()
        kept = []
        for f in _outputs(c):
            rel = _relative(f, out)
            if rel is None or not _kept(f):
                if str(f) not in left:
                    left.append(str(f))
                continue
            if f.exists():
                entries[f"files/{rel.as_posix()}"] = f.read_bytes()
                kept.append(str(rel))
        manifest["cells"][c.name] = {"digest": c.digest, "kept": kept, "left_out": left}
    _pack(target, entries)
    (target / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    return target


def _relative(path: Path, out: Path) -> Path | None:
    try:
        return path.relative_to(out)
    except ValueError:
        return None  # outside the results folder (a store in --data): never copied


def read_record(record: Path, out: Path, data: Path, profile: Profile) -> dict[str, dict]:
    """The markers of a record's cells that ``out`` does not have yet, each noting what the record
    left out; checks the record fits this study. Writes nothing."""
    path = record / MANIFEST
    if not path.is_file():
        raise UserError(f"--restore {record}: no {MANIFEST} there; pass the folder --publish wrote "
                        "(PUBLISH/results/record)")
    manifest = json.loads(path.read_text())
    if manifest["study_version"] != STUDY_VERSION or manifest["profile"] != profile.name:
        raise UserError(f"--restore {record}: a record of study version {manifest['study_version']} (profile "
                        f"{manifest['profile']}), not version {STUDY_VERSION} (profile {profile.name}): "
                        "run without --restore")
    if (manifest["out"], manifest["data"]) != (str(out), str(data)):
        raise UserError(f"--restore {record}: its cells name --out {manifest['out']} --data {manifest['data']} "
                        "in their arguments: pass those to continue it")
    markers, packed = {}, _unpack(record, markers=True)
    for name, entry in manifest["cells"].items():
        if not (out / "cells" / marker_file(name)).exists():
            markers[name] = {**json.loads(packed[f"cells/{marker_file(name)}"]), "restored_from": str(record),
                             "left_out": entry["left_out"], "kept": entry["kept"]}
    return markers


def restore(record: Path, out: Path, markers: dict[str, dict]) -> None:
    """Write ``read_record``'s markers and their kept files into ``out``."""
    (out / "cells").mkdir(parents=True, exist_ok=True)
    packed = _unpack(record, markers=False) if markers else {}
    for name, marker in markers.items():
        for rel in marker["kept"]:
            (out / rel).parent.mkdir(parents=True, exist_ok=True)
            (out / rel).write_bytes(packed[f"files/{Path(rel).as_posix()}"])
        (out / "cells" / marker_file(name)).write_text(json.dumps(marker, indent=1) + "\n")


def kept_values(marker: dict, out: Path) -> dict[str, pd.DataFrame] | None:
    """The values a rerun of a restored cell must write again (:data:`REPRODUCIBLE`), read from
    ``out``, where the restore put them, before anything runs; None: it kept none."""
    file, times = REPRODUCIBLE.get(marker.get("stage", ""), ("", ()))
    found = {rel: pd.read_csv(out / rel).drop(columns=list(times), errors="ignore")
             for rel in marker.get("kept", ()) if Path(rel).name == file and (out / rel).exists()}
    return found or None


def reproduced(before: dict[str, pd.DataFrame] | None, stage: str, out: Path) -> bool | None:
    """Whether a revived cell, run again into ``out``, wrote the values it had kept (:func:`kept_values`):
    its validation losses or its checkpoint selection, times aside; None: nothing to compare.
    Another CPU can train another model from the same seed, and then the record's other cells
    describe the first model while the cells run from now on use the second."""
    if not before:
        return None
    times = list(REPRODUCIBLE[stage][1])
    return all((out / rel).exists() and old.equals(pd.read_csv(out / rel).drop(columns=times, errors="ignore"))
               for rel, old in before.items())


def light(marker: dict) -> bool:
    """A restored cell some of whose left-out outputs are not here (yet)."""
    return any(not Path(p).exists() for p in marker.get("left_out", ()))


def revive(cells: list[Cell], status: dict[str, dict]) -> list[str]:
    """Mark for running again every light finished cell that a cell still to run needs, with its
    own light inputs, and every finished cell that wrote inside the folder of one run again (a
    training run replaces its folder, the selection in it included). Returns their names."""
    by_name = {c.name: c for c in cells}
    todo = [c for c in cells if status[c.name]["status"] == "todo"]
    while todo:
        c = todo.pop()
        for d in c.deps:
            if status[d]["status"] == "reused" and light(status[d]):
                status[d] = {"status": "todo", "revived": True, "restored": status[d]}
                todo += [by_name[d], *_inside(cells, status, by_name[d])]
    return [c.name for c in cells if status[c.name].get("revived")]


def in_order_of_need(todo: list[Cell], status: dict[str, dict]) -> list[Cell]:
    """``todo`` (the cells still to run, in plan order) in the order to start them: a revived cell
    takes the place of the first cell still to run that needs it (directly or through other revived
    cells), a cell revived for lying inside a rerun's folder the place of that rerun. A study
    stopped part-way has then recomputed only the inputs of what it reached. Ties keep plan order,
    which is topological, so every cell still follows its inputs."""
    place = {c.name: (math.inf if status[c.name].get("revived") else float(i)) for i, c in enumerate(todo)}
    needed_by: dict[str, list[str]] = {}
    for c in todo:
        for d in c.deps:
            needed_by.setdefault(d, []).append(c.name)
    revived = [c.name for c in todo if status[c.name].get("revived")]
    for _ in range(len(revived) + 1):  # a DAG: places only fall, and settle within its depth
        changed = False
        for name in revived:
            inside = status[name].get("inside")
            wanted = [place[n] for n in needed_by.get(name, ()) if n in place and status[n].get("inside") != name]
            new = min([*wanted, place[inside] if inside in place else math.inf])
            changed |= new < place[name]
            place[name] = min(place[name], new)
        if not changed:
            break
    index = {c.name: i for i, c in enumerate(todo)}
    return sorted(todo, key=lambda c: (place[c.name] if place[c.name] < math.inf else index[c.name], index[c.name]))


def not_reached(cell: Cell, status: dict[str, dict], why: str) -> dict:
    """The status of a cell a stopped study did not start: a revived cell is still finished, as
    restored (its record's files are untouched), unless the run whose folder holds it ran again."""
    s = status[cell.name]
    inside = s.get("inside")
    if s.get("revived") and (inside is None or status[inside]["status"] not in ("done", "failed")):
        return s["restored"]
    return {"status": "not run", "error": why}


def forget_inside(cells_dir: Path, rerun: Cell, status: dict[str, dict]) -> None:
    """A cell that ran again replaced its folder, and with it the outputs of the restored cells
    inside it (a training run's selection): their markers go, so no later invocation takes them
    for finished, even if this one stops before running them again."""
    for name, s in status.items():
        if s.get("inside") == rerun.name:
            (cells_dir / marker_file(name)).unlink(missing_ok=True)


def _inside(cells: list[Cell], status: dict[str, dict], rerun: Cell) -> list[Cell]:
    """Finished cells whose outputs lie in ``rerun``'s folder: they are run again after it."""
    if Path(rerun.out).suffix == ".zarr":
        return []
    top = Path(rerun.out)
    found = []
    for c in cells:
        if c is not rerun and status[c.name]["status"] == "reused" and top in Path(c.out).parents:
            status[c.name] = {"status": "todo", "revived": True, "inside": rerun.name, "restored": status[c.name]}
            found.append(c)
    return found
