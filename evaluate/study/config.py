"""The study's command line (``python -m evaluate.study``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from tawm_data.common.units import Seconds


@dataclass
class StudyConfig:
    """Run a study profile's cells (collect → train → prediction error → closed loop → learning
    curves) and write its tables, figures and report.md answering the paper's three questions."""

    profile: str = "default"
    """smoke (minutes), default (control periods 1–50 ms; tens of CPU-hours), paper-regime (10–500 ms,
    the paper's claim) or paper (its nine tasks: a GPU or a Dask cluster)."""
    out: Path | None = None
    """Results folder (default: results/study-<profile>). Finished cells in it are never rerun."""
    data: Path | None = None
    """Folder of the profile's stores <task>.zarr (default: data/study-<profile>); recorded when missing."""
    workers: int = 1
    """Local worker processes running cells side by side (1: in this process)."""
    scheduler: str | None = None
    """Address of a Dask scheduler (tcp://host:8786) whose workers run the cells (the dask extra;
    they must see --out and --data at the same paths)."""
    device: str = "auto"
    """Torch device of training and evaluation: auto (CUDA when present), cpu, cuda or cuda:N."""
    threads: int = 1
    """Torch CPU threads per cell (1 suits a shared CPU; 0: torch's default)."""
    publish: Path | None = None
    """Also copy report.md to PUBLISH/results.md and its figures to PUBLISH/results/ (e.g. docs)."""
    restore: Path | None = None
    """A study record (the folder --publish writes, e.g. docs/results/record) whose finished cells
    are put into --out first, so a fresh clone continues the committed study; the checkpoints and
    stores it leaves out are recomputed only when a cell still to run needs them."""
    stop_after: Seconds | None = None
    """Start no cell after this much wall time (e.g. 5400s) and write the report from what finished:
    cells already handed to a worker finish (a process pool holds up to workers + 1), the rest are
    reported as not run. Rerunning continues. None: run every cell."""
    list: bool = False
    """Print every cell and its state and exit, running nothing: the finished and unavailable cells,
    then those to run (todo, or recompute: a restored input whose left-out files a later cell
    needs) numbered in the order they would start, then what is left priced."""
    only: tuple[str, ...] = ()
    """Run only the cells whose names match one of these globs (e.g. '*fixed-25ms/*/seed0') and the
    cells they need; the others are reported not run. Empty: every cell."""
    progress: bool = True
    """Show a progress bar over cells."""

    def out_path(self) -> Path:
        return self.out if self.out is not None else Path("results") / f"study-{self.profile}"

    def data_path(self) -> Path:
        return self.data if self.data is not None else Path("data") / f"study-{self.profile}"
