"""Will a collection fit? Lower bounds of its size on disk and in memory, before anything is written.

Rows are the store's dtypes (docs/design.md §4) at half their size on disk; in memory each
in-flight episode counts three times (worker, pickle, writer) plus every episode job's plan.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from tawm_data.common.errors import UserError
from tawm_data.common.observation import ACTION_DIM, FRAME_DIM

DISK_FRACTION = 0.5  # compressed / raw, on the low side of what zstd reaches on recorded stores
PLAN_BYTES_PER_EPISODE = 200  # one planned EpisodeJob and its behaviour label (measured: ~175)
GB = 1e9


def row_bytes(state_size: int) -> int:
    """Bytes of one row of every data array (sim_state f8, frame f4, action f4, time f8,
    hold i8, reward f4, success bool)."""
    return 8 * state_size + 4 * FRAME_DIM + 4 * ACTION_DIM + 8 + 8 + 4 + 1


def available_memory() -> int | None:
    """Bytes of memory available to new allocations (Linux: MemAvailable), None if unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def nearest_existing(path: Path) -> Path:
    probe = path
    while not probe.exists():
        probe = probe.parent
    return probe


def check_fits(out: Path, n_episodes: int, rows_per_episode: int, state_size: int, workers: int) -> None:
    """Refuse a collection that cannot fit on the disk under ``out`` or in memory."""
    per_row = row_bytes(state_size)
    disk = n_episodes * rows_per_episode * per_row * DISK_FRACTION
    free = shutil.disk_usage(nearest_existing(out)).free
    if disk > free:
        raise UserError(f"{n_episodes:,} episodes of {rows_per_episode:,} rows need at least {disk / GB:,.1f} GB "
                        f"on disk, {free / GB:,.1f} GB are free under {out}: record fewer or shorter episodes "
                        "(--episodes, --episode-length) or choose another --out")
    in_flight = 3 * max(workers, 1) + 1  # queued, running and being written
    memory = n_episodes * PLAN_BYTES_PER_EPISODE + in_flight * 3 * rows_per_episode * per_row
    have = available_memory()
    if have is not None and memory > have:
        raise UserError(f"this collection needs at least {memory / GB:,.1f} GB of memory ({n_episodes:,} planned "
                        f"episodes, {in_flight} episodes of {rows_per_episode:,} rows in flight), "
                        f"{have / GB:,.1f} GB are available: record fewer or shorter episodes or use fewer --workers")
