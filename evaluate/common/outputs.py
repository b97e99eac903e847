"""Tidy tables and provenance, written the same way by every evaluation."""

from __future__ import annotations

import json
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from tawm_data.common import provenance


def jsonable(obj: Any) -> Any:
    """``obj`` (a dataclass, dict, list, ...) as plain JSON values; paths and the rest become strings."""
    if is_dataclass(obj) and not isinstance(obj, type):
        obj = asdict(obj)
    return json.loads(json.dumps(obj, default=str))


def write_table(df: pd.DataFrame, stem: Path, formats: tuple[str, ...] = ("csv", "parquet")) -> list[Path]:
    """``df`` as ``stem.csv`` and ``stem.parquet`` (or the ``formats`` given); the paths written."""
    paths = []
    for fmt in formats:
        path = stem.with_suffix(f".{fmt}")
        getattr(df, f"to_{fmt}")(path, index=False)
        paths.append(path)
    return paths


def write_provenance(path: Path, config: Any, **extra: Any) -> Path:
    """``provenance.json``: the run's config, library versions, git commit, and ``extra`` fields."""
    record = {"config": jsonable(config), "versions": provenance.versions(), "git_commit": provenance.git_commit()}
    path.write_text(json.dumps(record | jsonable(extra), indent=1))
    return path
