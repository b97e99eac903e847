"""``python -m evaluate.spectral``: how fast do a task's dynamics move, and what does sampling at Δt lose?

The paper (§3.2) argues from Nyquist–Shannon but never measures f_max; this measures it from
high-rate stores: spectra, f_max(q) with bootstrap intervals, Δt_max = 1/(2·f_max), and aliasing
at each Δt, as tables and figures under ``--out`` (docs/evaluation.md).
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path

import pandas as pd
import tyro

from evaluate.common.outputs import write_table
from evaluate.spectral.analysis import SpectralResult, analyse
from evaluate.spectral.config import DEFAULT_DT_GRID, DEFAULT_TASKS, TABLES, SpectralConfig
from evaluate.spectral.data import GROUPS, Recording, by_task
from tawm_data.common.errors import UserError, cli_main
from tawm_data.common.paths import check_writable
from tawm_data.common.provenance import git_commit, versions
from tawm_data.common.units import format_ms, steps_of


def validate(cfg: SpectralConfig) -> None:
    """Checks that need no data; raises UserError naming the problem and the fix."""
    if not cfg.fractions or any(not 0.0 < q < 1.0 for q in cfg.fractions):
        raise UserError(f"--fractions must be in (0, 1), like 0.99 0.95 (got {cfg.fractions})")
    unknown = sorted(set(cfg.relevant_groups) - set(GROUPS))
    if unknown or not cfg.relevant_groups:
        raise UserError(f"--relevant-groups {unknown or '(none)'}: use some of {', '.join(GROUPS)}")
    if cfg.bootstrap < 1:
        raise UserError(f"--bootstrap must be at least 1 (got {cfg.bootstrap})")
    if not 0.0 < cfg.confidence < 1.0:
        raise UserError(f"--confidence must be in (0, 1), like 0.95 (got {cfg.confidence})")
    if not cfg.dt_grid:
        raise UserError("--dt-grid needs at least one Δt, like 1ms 5ms 20ms")
    if cfg.segment <= 0:
        raise UserError("--segment must be positive, like 2s")
    check_writable(cfg.out, "--out")


def store_paths(cfg: SpectralConfig) -> list[Path]:
    """The stores to read: the given ones, or the default dataset (which must exist)."""
    if cfg.store:
        missing = [p for p in cfg.store if not p.exists()]
        if missing:
            raise UserError(f"no store at {missing[0]}; record one with python -m tawm_data.collect")
        return list(cfg.store)
    paths = [Path("data") / f"{t}.zarr" for t in DEFAULT_TASKS]
    missing = [p for p in paths if not p.exists()]
    if missing:
        raise UserError(f"the default dataset is missing {', '.join(map(str, missing))}: "
                        "record it with python -m tawm_data.collect (or pass --store PATH ...)")
    return paths


def task_grids(cfg: SpectralConfig, recordings: dict[str, Recording]) -> dict[str, list[float]]:
    """Each task's Δt grid. A given grid must fit h exactly; the default keeps what h divides."""
    is_default = cfg.dt_grid == DEFAULT_DT_GRID
    out = {}
    for task, rec in recordings.items():
        if is_default:
            grid = [dt for dt in cfg.dt_grid if _divides(dt, rec.h)]
        else:
            grid = [steps_of(dt, rec.h, what=f"--dt-grid value for {task}") * rec.h for dt in cfg.dt_grid]
        out[task] = sorted(set(grid))
    return out


def _divides(dt: float, h: float) -> bool:
    k = round(dt / h)
    return k >= 1 and abs(k * h - dt) <= 1e-9 * max(1.0, dt)


def provenance(cfg: SpectralConfig, recordings: dict[str, Recording], grids: dict[str, list[float]]) -> dict:
    """What made the tables: config, versions, commit, and each store with its manifest digests."""
    config = {k: (str(v) if isinstance(v, Path) else [str(x) for x in v] if k == "store" else v)
              for k, v in asdict(cfg).items()}
    libs = versions() | versions(("scipy", "pandas", "seaborn"))
    return {"command": "python -m evaluate.spectral", "argv": sys.argv[1:], "config": config,
            "versions": libs, "git_commit": git_commit(),
            "dt_grid_ms": {t: [format_ms(dt) for dt in g] for t, g in grids.items()},
            "stores": [src for rec in recordings.values() for src in rec.sources]}


def write_tables(result: SpectralResult, out: Path, prov: dict) -> list[Path]:
    """Every table as csv and parquet (psd: parquet only), plus provenance.json beside them."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in TABLES:
        written += write_table(getattr(result, name), out / name)
    written += write_table(result.psd, out / "psd", formats=("parquet",))
    (out / "provenance.json").write_text(json.dumps(prov, indent=2, default=str))
    written.append(out / "provenance.json")
    return written


def run(cfg: SpectralConfig) -> SpectralResult:
    """Analyse the stores of ``cfg``, write tables, provenance and figures under ``cfg.out``."""
    validate(cfg)
    recordings = by_task(store_paths(cfg))
    grids = task_grids(cfg, recordings)
    result = analyse(recordings, cfg, grids)
    write_tables(result, cfg.out, provenance(cfg, recordings, grids))
    if cfg.figures:
        # matplotlib is imported only when figures are asked for
        from evaluate.spectral.plots import write_figures

        write_figures(result, cfg, cfg.out)
    return result


def headline(result: SpectralResult, cfg: SpectralConfig) -> pd.DataFrame:
    """Δt_max per task at the first fraction, both bases, with the aliasing and rebuild cost at the grid's Δt."""
    s = result.summary
    s = s[(s["behaviour"] == "all") & (s["fraction"] == cfg.fractions[0])]
    rows = []
    for task, t in s.groupby("task", sort=False):
        chosen = t[t["basis"] == cfg.basis].iloc[0]
        other = t[t["basis"] != cfg.basis]
        row = {"task": task, "fastest_group": chosen.fastest_group, "fastest_dim": chosen.fastest_dim,
               "f_max_hz": chosen.f_max_hz, "dt_max_ms": chosen.dt_max_ms, "dt_max_ci_low_ms": chosen.dt_max_ci_low_ms,
               "dt_max_ci_high_ms": chosen.dt_max_ci_high_ms,
               f"dt_max_{'position' if cfg.basis == 'velocity' else 'velocity'}_ms":
                   other.dt_max_ms.iloc[0] if len(other) else float("nan"),
               "dt_max_grid_ms": chosen.dt_max_grid_ms, "paper_dt_ms": chosen.dt_max_grid_ms / 10,
               "n_episodes": chosen.n_episodes}
        row.update(_cost_at(result.aliasing, task, cfg, chosen.dt_max_grid_ms))
        rows.append(row)
    return pd.DataFrame(rows)


def _cost_at(aliasing: pd.DataFrame, task: str, cfg: SpectralConfig, dt_ms: float) -> dict:
    a = aliasing[(aliasing.task == task) & (aliasing.behaviour == "all") & (aliasing.level == "task")
                 & ((aliasing.dt_ms - dt_ms).abs() < 1e-9)]
    get = {(m, b): v for m, b, v in zip(a.metric, a.basis, a.value, strict=True)}
    return {"aliased_fraction": get.get(("aliased_fraction", cfg.basis), float("nan")),
            "rebuild_nrmse_linear": get.get(("nrmse_linear", "position"), float("nan"))}


CONVERSION = ("Δt here is the control period (docs/design.md §1). In the paper's stepping (the authors' code) an "
              "agent step runs 10·Δt of physics, so a control period Δt is the paper's Δt = Δt/10 (paper_dt_ms); "
              "the paper's 1–50 ms range is 10–500 ms of control period.")


@cli_main
def main() -> None:
    cfg = tyro.cli(SpectralConfig)
    result = run(cfg)
    with pd.option_context("display.width", 200, "display.max_columns", 20, "display.precision", 3):
        print(f"Δt_max = 1/(2·f_max), {cfg.basis} spectra (group f_max: {cfg.group_fmax}), q = {cfg.fractions[0]:g}, "
              "all episodes; aliased power and linear rebuild error (std units) at dt_max_grid_ms:")
        print(headline(result, cfg).to_string(index=False))
        print(CONVERSION)
    print(f"tables, figures and provenance.json in {cfg.out}")

