"""``python -m tawm_data.export STORE --dt 10ms --format {minari,d4rl,hdf5} --out PATH``.

``minari`` writes one dataset per Δt (id ``mw-<task>/dt-<Δt>-v0``, ``2.5ms`` as ``2p5ms``), ``d4rl``
one HDF5 file of transitions or of episodes (tawm_data.exports.layout), ``hdf5`` the whole store,
which ``--import-hdf5`` turns back into one. An exported episode is a maximal chain of exact
Δt-steps within one recorded episode (docs/design.md §5, tawm_data.resampling.chains), ending by
truncation, never termination. Bad input is refused in one line before anything is written; the
output is renamed into place only when complete.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import tyro

from tawm_data.common.errors import UserError, cli_main
from tawm_data.common.paths import check_writable
from tawm_data.common.provenance import git_commit, versions
from tawm_data.common.units import format_ms, parse_time
from tawm_data.exports.layout import DEFAULT_SHAPE, SHAPES
from tawm_data.inspect import CHAINS_HEADER, render_chains
from tawm_data.resampling.chains import (
    EPISODE_CUT,
    chain_table,
    chains,
    fixed_rate_advice,
    whole_episodes,
)
from tawm_data.resampling.resample import Dataset
from tawm_data.storage.integrity import verify
from tawm_data.storage.store import Store

FORMATS = ("minari", "d4rl", "hdf5")


def _positive_times(args: list[str]) -> list[float]:
    # units.parse_time reads "-5ms" as a number without a unit; say what is really wrong.
    for a in args:
        if a.strip().startswith("-"):
            raise UserError(f"--dt {a} is not positive: a control period is > 0, e.g. 10ms")
    return [parse_time(a) for a in args]


DtList = Annotated[list[float], tyro.constructors.PrimitiveConstructorSpec(
    nargs="*", metavar="TIME [TIME ...]", instance_from_str=_positive_times,
    is_instance=lambda x: isinstance(x, list), str_from_instance=lambda xs: [format_ms(x) for x in xs])]


@dataclass
class ExportConfig:
    """Export a tawm store at chosen Δt to Minari or D4RL, or the whole store to/from HDF5."""

    store: tyro.conf.Positional[Path | None] = None
    """The store to export (omit it with --import-hdf5)."""
    dt: DtList = field(default_factory=list)
    """Control periods with units (minari: one dataset each; d4rl: all in one file). Not for hdf5."""
    format: str = ""
    """Output format: minari, d4rl or hdf5."""
    out: Path | None = None
    """Output path (must not exist): a datasets folder (minari), an .hdf5 file, or a .zarr store (import)."""
    import_hdf5: Path | None = None
    """Turn an HDF5 file written by --format hdf5 back into a store at --out."""
    min_steps: int = 1
    """minari/d4rl: drop chains of fewer Δt-steps than this (1 keeps every exact transition)."""
    shape: str = ""
    """minari/d4rl: transitions (d4rl's default), chains (minari's default) or episodes (whole ones)."""


def provenance(ds: Dataset) -> dict[str, Any]:
    """What the export was made from and by (JSON-able), stored beside the exported data."""
    attrs = ds.store.attrs
    return {
        "source_store": str(ds.path.resolve()), "store_fingerprint": ds.fingerprint, "task": ds.task,
        "physics_dt": ds.physics_dt, "store_versions": attrs.get("versions", {}),
        "store_git_commit": attrs.get("git_commit", "unknown"), "store_config": attrs.get("config", {}),
        "export_versions": versions(), "export_git_commit": git_commit(), "episode_cut": EPISODE_CUT,
    }


# -- validation: everything is checked before anything is written --------------------------------
def check_out(out: Path | None, what: str) -> Path:
    if out is None:
        raise UserError(f"give --out PATH: where to write the {what}")
    if out.exists() or out.is_symlink():
        raise UserError(f"{out} exists: remove it or choose another --out (exports never overwrite)")
    check_writable(out, "--out", folder=False)
    return out


def open_verified(path: Path | None) -> Store:
    """The store at ``path``, refused if it is missing, empty, or fails verification."""
    if path is None:
        raise UserError("give the STORE to export (or --import-hdf5 FILE to import one)")
    if not path.exists():
        raise UserError(f"{path} does not exist: give the path of a store made by tawm_data.collect")
    store = Store(path, checked=False)  # verify reports every problem below
    if store.n_episodes == 0:
        raise UserError(f"{path} is empty (no complete episode): record some with python -m tawm_data.collect")
    problems = verify(store)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise UserError(f"{path} fails verification: {problems[0]}{more}; see python -m tawm_data.verify "
                        f"{path}, then re-record it or finish it with collect --resume")
    return store


def check_shape(fmt: str, shape: str) -> str:
    """The export shape for ``fmt`` (its default when empty), or a UserError naming the choices."""
    shape = shape or DEFAULT_SHAPE[fmt]
    allowed = SHAPES if fmt == "d4rl" else SHAPES[1:]
    if shape not in allowed:
        raise UserError(f"--shape {shape!r} is not one for --format {fmt}: use one of {', '.join(allowed)}")
    return shape


def check_dts(ds: Dataset, dts: list[float], min_steps: int, shape: str = "chains") -> list[int]:
    """k of every requested Δt (sorted, unique), or a UserError naming the Δt and the fix."""
    if not dts:
        raise UserError("give --dt with a unit, e.g. --dt 10ms (several values: one dataset each)")
    if min_steps < 1:
        raise UserError(f"--min-steps must be >= 1 (got {min_steps})")
    longest = float((ds.ends - ds.starts - 1).max()) * ds.physics_dt
    ks = []
    for dt in sorted(set(dts)):
        if dt <= 0:
            raise UserError(f"--dt {format_ms(dt)} is not positive: a control period is > 0, e.g. 10ms")
        if dt > longest + 1e-12:
            raise UserError(f"--dt {format_ms(dt)} is longer than the longest episode ({format_ms(longest)}); "
                            "choose a shorter Δt or record longer episodes")
        k = ds.check_dt(dt)  # not a multiple of h, or no exact transition: names the nearest that work
        if len(chains(ds, k, min_steps)[0]) == 0:
            raise UserError(f"no chain of >= {min_steps} exact steps at Δt = {format_ms(dt)}; lower --min-steps")
        if shape == "episodes" and len(whole_episodes(ds, k)[0]) == 0:
            raise UserError(f"no recorded episode is whole at Δt = {format_ms(dt)} (its holds are off the Δt "
                            f"grid): use --shape chains, or record with --schedule fixed --max-hold {format_ms(dt)}")
        ks.append(k)
    return ks


@contextmanager
def staged(out: Path) -> Iterator[Path]:
    """A temporary path beside ``out``, renamed to ``out`` when the block succeeds, else removed."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.partial")
    _remove(tmp)
    try:
        yield tmp
        tmp.rename(out)
    finally:
        _remove(tmp)


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()


# -- entry points ----------------------------------------------------------------------------------
def export(cfg: ExportConfig) -> str:
    """Run one export or import as configured; returns a line saying what was written."""
    if cfg.import_hdf5 is not None:
        return _import(cfg)
    if cfg.format not in FORMATS:
        raise UserError(f"unknown --format {cfg.format!r}: use one of {', '.join(FORMATS)}")
    out = check_out(cfg.out, f"{cfg.format} export")
    store = open_verified(cfg.store)
    if cfg.format == "hdf5":
        from tawm_data.exports.hdf5 import write_store_hdf5

        if cfg.dt:
            raise UserError("--format hdf5 exports the whole store at h, not one Δt: drop --dt")
        with staged(out) as tmp:
            summary = write_store_hdf5(store, tmp)
        return f"wrote {out}: {summary}"
    shape = check_shape(cfg.format, cfg.shape)
    ds = Dataset(store)
    ks = check_dts(ds, cfg.dt, cfg.min_steps, shape)
    if cfg.format == "minari":
        from tawm_data.exports.minari import require_minari, write_minari

        require_minari()
        with staged(out) as tmp:
            summary = write_minari(ds, ks, tmp, cfg.min_steps, provenance(ds), shape)
    else:
        from tawm_data.exports.hdf5 import write_d4rl

        with staged(out) as tmp:
            summary = write_d4rl(ds, ks, tmp, cfg.min_steps, provenance(ds), shape)
    # What an episode-based loader would keep of each Δt, before the user finds out by loss.
    records = chain_table(ds, ks).to_dict(orient="records")
    advice = "".join(f"{line}\n" for line in fixed_rate_advice(records))
    return f"{CHAINS_HEADER}\n{render_chains(records)}\n{advice}wrote {out}: {summary}"


def _import(cfg: ExportConfig) -> str:
    from tawm_data.exports.hdf5 import check_store_hdf5, read_store_hdf5

    if cfg.store is not None or cfg.format or cfg.dt:
        raise UserError("--import-hdf5 takes only --out: drop STORE, --format and --dt")
    out = check_out(cfg.out, "imported store")
    check_store_hdf5(cfg.import_hdf5)
    with staged(out) as tmp:
        summary = read_store_hdf5(cfg.import_hdf5, tmp)
        problems = verify(Store(tmp))
        if problems:
            raise UserError(f"{cfg.import_hdf5} does not import to a store that verifies: {problems[0]}; "
                            "export it again from the original store")
    return f"imported {cfg.import_hdf5} -> {out}: {summary}, verifies"


@cli_main
def main() -> None:
    cfg = tyro.cli(ExportConfig)
    print(export(cfg))


if __name__ == "__main__":
    main()
