"""Δt grids as the evaluation command lines take them (``--dt-grid``)."""

from __future__ import annotations

from tawm_data.common.errors import UserError
from tawm_data.common.units import parse_time

PAPER_GRID_MS = (1.0, 2.5, 5.0, 10.0, 20.0, 30.0, 50.0)
"""The control periods of the paper's figures, read as this project's Δt (docs/design.md §1)."""


def parse_grid(values: list[str]) -> list[float]:
    if values == ["paper"]:
        return [ms / 1000 for ms in PAPER_GRID_MS]
    if "paper" in values:
        raise UserError("--dt-grid takes either the word 'paper' or a list of times, not both")
    return [parse_time(v) for v in values]
