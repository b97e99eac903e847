"""The spectral analysis's configuration: what ``python -m evaluate.spectral`` takes."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from evaluate.spectral.data import GROUPS
from tawm_data.common.units import Seconds, SecondsList

DEFAULT_DT_GRID = [0.0005, 0.001, 0.0025, 0.005, 0.01, 0.02, 0.03, 0.05]
DEFAULT_TASKS = ("lever-pull-v3", "sweep-into-v3", "handle-pull-v3")  # what python -m tawm_data.collect records
TABLES = ("fmax", "aliasing", "summary")


@dataclass
class SpectralConfig:
    """Spectra, f_max, Δt_max and aliasing of high-rate tawm stores (Nyquist–Shannon, paper §3.2)."""

    store: list[Path] = field(default_factory=list)
    """Stores to analyse (one task's are pooled). None: the default dataset in data/."""
    out: Path = Path("results/spectral")
    """Folder for the tables, figures and provenance.json."""
    fractions: list[float] = field(default_factory=lambda: [0.99, 0.95])
    """Power fractions q for f_max; the first one sets the recommended Δt_max."""
    basis: Literal["velocity", "position"] = "velocity"
    """Spectra the recommendation uses: of the finite-difference velocity, or of the frame itself."""
    relevant_groups: list[str] = field(default_factory=lambda: list(GROUPS))
    """Groups whose fastest one sets the task's Δt_max (hand, gripper, object)."""
    dt_grid: SecondsList = field(default_factory=lambda: list(DEFAULT_DT_GRID))
    """Δt values for aliasing and reconstruction (with units); the default drops those h does not divide."""
    segment: Seconds = 2.0
    """Welch segment length, shortened to the shortest episode."""
    bootstrap: int = 200
    """Bootstrap replicates for the f_max intervals."""
    confidence: float = 0.95
    """Confidence level of the bootstrap intervals."""
    group_fmax: Literal["pooled", "max"] = "pooled"
    """A group's f_max: of its dimensions' summed PSD, or the largest of its dimensions' f_max."""
    min_std: float = 1e-4
    """Minimum within-episode std of a dimension that counts (m, or quaternion units)."""
    seed: int = 0
    """Seed of the bootstrap."""
    figures: bool = True
    """Write the seaborn figures (off: tables only)."""
