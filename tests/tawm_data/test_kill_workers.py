"""``collect --workers 2`` killed with SIGKILL or stopped with Ctrl-C: no worker outlives it, Ctrl-C
prints one line, and ``--resume`` then finishes the store."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tawm_data.storage.integrity import verify
from tawm_data.storage.store import Store
from tests.tawm_data.test_kill_resume import _episodes

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads /proc")]

ARGS = ["--task", "lever-pull-v3", "--episodes", "8", "--episode-length", "0.4s", "--workers", "2", "--seed", "5"]


def _children(pid: int) -> set[int]:
    kids: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids |= {int(c) for c in (task / "children").read_text().split()}
        except OSError:
            pass
    return kids


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def _start(out: Path, *extra: str) -> tuple[subprocess.Popen, set[int]]:
    """collect with two workers, once an episode is visible; returns it and its worker pids."""
    proc = subprocess.Popen([sys.executable, "-m", "tawm_data.collect", *ARGS, "--out", str(out), *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while proc.poll() is None and _episodes(out) < 1 and time.monotonic() < deadline:
        time.sleep(0.02)
    workers = _children(proc.pid)
    assert proc.poll() is None and len(workers) >= 2, "collect must still be running, with its workers"
    return proc, workers


def _gone(pids: set[int], wait_s: float = 20.0) -> bool:
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        if not any(_alive(p) for p in pids):
            return True
        time.sleep(0.1)
    return False


def test_sigkill_of_the_parent_ends_its_workers(tmp_path):
    for i in range(2):
        proc, workers = _start(tmp_path / f"k{i}.zarr")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        survivors = workers if _gone(workers) is False else set()
        for pid in survivors:  # leave nothing behind, then fail
            subprocess.run(["kill", "-9", str(pid)], check=False)
        assert not survivors, f"workers {sorted(survivors)} outlived their parent"


def test_ctrl_c_is_one_line_ends_the_workers_and_resume_finishes(tmp_path):
    out = tmp_path / "c.zarr"
    proc, workers = _start(out)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert err.strip().splitlines()[-1].startswith("interrupted: kept "), err
    assert "rerun the same command with --resume" in err
    assert _gone(workers)
    done = subprocess.run([sys.executable, "-m", "tawm_data.collect", *ARGS, "--out", str(out), "--resume"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert verify(Store(out)) == [] and Store(out).n_episodes == 8
