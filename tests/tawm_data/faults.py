"""Helpers of the fault tests: damaged copies of a store, an unwritable folder, a closed port."""

from __future__ import annotations

import shutil
import socket
from pathlib import Path

import numpy as np
import pytest
import zarr

from tawm_data.storage.store import Store
from tests.conftest import TINY_LENGTH_S

# The arguments tests/conftest.py's tiny_store was recorded with (so --resume accepts them).
TINY_STORE_ARGS = ["--task", "lever-pull-v3", "--episodes", "4", "--episode-length", f"{TINY_LENGTH_S}s", "--seed", "0",
                   "--workers", "1"]


def copy_store(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def chunk_files(path: Path, name: str) -> list[Path]:
    return sorted(p for p in (path / name / "c").rglob("*") if p.is_file())


def set_rows(path: Path, key: str, rows: slice | int, value, reseal: bool = False) -> None:
    """Overwrite ``data/<key>[rows]``; ``reseal`` rewrites the manifest so it matches (what a
    resume over a damaged store used to do), leaving only the invariants to catch it."""
    zarr.open_group(str(path), mode="r+")[f"data/{key}"][rows] = value
    if reseal:
        Store(path, mode="a").write_manifest()


def first_hold(path: Path) -> slice:
    hold = Store(path, checked=False).read("data/hold")
    return slice(0, int(np.argmax(hold != hold[0])))


def one_line(err: str) -> bool:
    return len(err.strip().splitlines()) == 1 and "Traceback" not in err


def closed_port() -> int:
    """A local TCP port that nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _writable(folder: Path) -> bool:
    try:
        (folder / ".probe").mkdir()
    except OSError:
        return False
    (folder / ".probe").rmdir()
    return True


def unwritable_folder(tmp_path: Path) -> Path:
    """A folder this process cannot write in: mode 0o500, or (root ignores modes) /sys."""
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    if not _writable(locked):
        return locked
    locked.chmod(0o700)
    if Path("/sys").is_dir() and not _writable(Path("/sys")):
        return Path("/sys")
    pytest.skip("no folder here refuses writes to this user")
