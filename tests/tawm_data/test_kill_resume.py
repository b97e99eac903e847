"""SIGKILL the recorder at random moments: the store always opens, holds no partial episode, and
``--resume`` finishes it so that it equals an uninterrupted run with the same arguments."""

import signal
import subprocess
import sys
import time

import numpy as np

from tawm_data.common.errors import UserError
from tawm_data.storage.integrity import check_rows
from tawm_data.storage.store import Store

ARGS = ["--task", "lever-pull-v3", "--episodes", "10", "--episode-length", "0.4s", "--workers", "1", "--seed", "3"]
KILL_AFTER_EPISODES = (2, 4, 7)


def _collect(out, *extra):
    return [sys.executable, "-m", "tawm_data.collect", *ARGS, "--out", str(out), *extra]


def _episodes(path):
    try:
        return Store(path, checked=False).n_episodes
    except (UserError, OSError, ValueError, KeyError):
        return -1  # not created yet, or its metadata is being written


def _kill_after(out, target, rng):
    """Run the recorder until ``target`` episodes are visible, then SIGKILL it a random moment
    later (mid-episode or mid-write). Returns whether it was still running when killed."""
    proc = subprocess.Popen(_collect(out, *(["--resume"] if out.exists() else [])),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while proc.poll() is None and _episodes(out) < target:
        time.sleep(0.01)
    time.sleep(rng.uniform(0.0, 0.15))
    killed = proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    return killed


def test_sigkill_at_random_moments_then_resume_equals_uninterrupted(tmp_path):
    reference = tmp_path / "ref.zarr"
    subprocess.run(_collect(reference), check=True, capture_output=True, timeout=300)
    out = tmp_path / "killed.zarr"
    rng = np.random.default_rng(0)
    kills = 0
    for target in KILL_AFTER_EPISODES:
        kills += _kill_after(out, target, rng)
        store = Store(out, checked=False)  # must always open (unfinished: no manifest yet)
        assert check_rows(store, store.load()) == [], f"after the kill at {target} episodes"
        lengths = np.diff(np.concatenate([[0], store.episode_ends]))
        assert np.all(lengths == 801), "only whole episodes are visible"
        assert store.n_episodes < 10
    assert kills == len(KILL_AFTER_EPISODES), "each run must be interrupted while recording"
    subprocess.run(_collect(out, "--resume"), check=True, capture_output=True, timeout=300)
    assert Store(out).digests() == Store(reference).digests()
