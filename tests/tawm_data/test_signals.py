"""SIGTERM (what Dask, schedulers and containers send) is reported as Ctrl-C is: one line saying
what was kept and how to resume, exit status 143; the handler is the CLI's alone."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from tawm_data.common.errors import TERMINATED_EXIT, cli_main, on_interrupt
from tawm_data.storage.integrity import verify
from tawm_data.storage.store import Store
from tests.tawm_data.test_kill_resume import _episodes


def test_sigterm_inside_a_cli_says_what_was_kept_and_exits_143(capsys):
    @cli_main
    def main() -> None:
        with on_interrupt(lambda: "kept 3 of 8 episodes; rerun with --resume"):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises before this ends

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(SystemExit) as exit_:
        main()
    assert exit_.value.code == TERMINATED_EXIT
    assert capsys.readouterr().err.strip() == "terminated (SIGTERM): kept 3 of 8 episodes; rerun with --resume"
    assert signal.getsignal(signal.SIGTERM) is before  # restored for the caller


ARGS = ["--task", "lever-pull-v3", "--episodes", "30", "--episode-length", "0.4s", "--workers", "1", "--seed", "4"]


def test_collect_stopped_by_sigterm_says_so_and_resume_finishes(tmp_path):
    out = tmp_path / "t.zarr"
    cmd = [sys.executable, "-m", "tawm_data.collect", *ARGS, "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while proc.poll() is None and _episodes(out) < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, "collect finished before it could be stopped"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == TERMINATED_EXIT and "Traceback" not in err, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("terminated (SIGTERM): kept ") and "--resume" in last, err
    kept = Store(out, checked=False).n_episodes
    assert 1 <= kept < 30
    done = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert verify(Store(out)) == [] and Store(out).n_episodes == 30
