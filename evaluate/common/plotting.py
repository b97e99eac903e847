"""The figures' backend (Agg outside a notebook, the kernel's inside) and how they are saved."""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

if "ipykernel" not in sys.modules:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plt", "save"]


def save(fig, path: Path, dpi: int = 120) -> Path:
    """Write ``fig`` (a matplotlib Figure, or a seaborn grid) to ``path`` and free it."""
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(getattr(fig, "figure", fig))
    return path
