"""Shared fixtures: small real stores recorded once per test session (CPU, seconds)."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_configure(config):
    """Under pytest-xdist (scripts/test.sh runs one worker per core), each worker's torch gets its
    share of the cores: two workers each spinning two OpenMP threads on two cores run slower than
    one. A test that needs a thread count sets its own (test_fused)."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "0") or 0)
    if workers > 1:
        import torch

        torch.set_num_threads(max(1, (os.cpu_count() or 1) // workers))


def record_store(out: Path, task: str = "lever-pull-v3", episodes: int = 4, length: float = 1.0,
                 seed: int = 0, workers_override: int = 1, **kwargs) -> Path:
    """Record a small store with the real recorder (in process unless ``workers_override`` > 1)."""
    from tawm_data.collect import CollectConfig, collect

    cfg = CollectConfig(task=[task], episodes=episodes, episode_length=length, seed=seed,
                        out=out, workers=workers_override, **kwargs)
    collect(cfg)
    return out


TINY_LENGTH_S = 1.5
"""Episode length of the tiny store (tests that rebuild or resume it use the same)."""


@pytest.fixture(scope="session")
def tiny_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """lever-pull-v3, 4 episodes of 1.5 s at h = 0.5 ms (the default behaviour mix and hold schedule). Its
    holds reach 50 ms, the top of the trainer's default Δt range (training on it is refused else)."""
    path = record_store(tmp_path_factory.mktemp("stores") / "lever-pull-v3.zarr", length=TINY_LENGTH_S)
    from tawm_data.resampling.resample import Dataset

    ds = Dataset.load(path)
    assert round(ds.max_k * ds.physics_dt, 6) >= 0.05, "the tiny store's holds no longer reach 50 ms"
    return path


@pytest.fixture(scope="session")
def small_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """lever-pull-v3, 12 episodes of 2 s at h = 0.5 ms: enough to train and split by episode."""
    return record_store(tmp_path_factory.mktemp("stores") / "lever-pull-small.zarr", episodes=12, length=2.0, seed=1)


TINY_SPLIT = dict(min_val_episodes=1, every_kind=False)
"""TrainConfig split checks relaxed for the test stores (a few episodes, not every kind in every split)."""
TINY_SPLIT_ARGS = ["--min-val-episodes", "1", "--no-every-kind"]


@pytest.fixture(scope="session")
def grid_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """lever-pull-v3, 6 episodes of 0.2 s at h = 0.5 ms, each at one grid period up to 5 ms."""
    return record_store(tmp_path_factory.mktemp("stores") / "lever-pull-grid.zarr", episodes=6, length=0.2,
                        seed=2, schedule="grid", max_hold=0.005)


def run_cli(monkeypatch, capsys, main: Callable[[], None], prog: str, *args) -> tuple[int, str, str]:
    """Run a CLI's ``main`` in-process (a subprocess per case would spend seconds importing
    torch); returns (exit code, stdout, stderr)."""
    monkeypatch.setattr(sys, "argv", [prog, *map(str, args)])
    code = 0
    try:
        main()
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err
