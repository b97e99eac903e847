"""The evaluations against damaged stores, bad outputs, an unreachable scheduler and Ctrl-C:
one line each, nothing written."""

from __future__ import annotations

import numpy as np
import pytest

from evaluate.closed_loop import cli as closed_loop
from evaluate.prediction_error import cli as prediction_error
from evaluate.spectral import cli as spectral
from tests.conftest import run_cli
from tests.tawm_data.faults import closed_port, copy_store, one_line, set_rows

CLOSED_LOOP = ["--controllers", "expert", "random", "--dt-grid", "10ms", "--episodes", "1", "--episode-length", "0.05s",
               "--no-progress"]


@pytest.fixture(scope="module")
def nan_frames(tiny_store, tmp_path_factory):
    """A copy of tiny_store with one NaN frame under a manifest that matches it."""
    path = copy_store(tiny_store, tmp_path_factory.mktemp("bad") / "lever-pull-v3.zarr")
    set_rows(path, "frame", 9, np.nan, reseal=True)
    return path


def test_prediction_error_and_spectral_refuse_a_damaged_store(nan_frames, tmp_path, monkeypatch, capsys):
    for main, args in ((prediction_error.main, ["--store", nan_frames, "--references", "hold"]),
                       (spectral.main, ["--store", nan_frames])):
        code, _, err = run_cli(monkeypatch, capsys, main, "cli", *args, "--out", tmp_path / "out")
        assert code == 2 and "data/frame has non-finite values" in err and one_line(err), err
        assert not (tmp_path / "out").exists()


def test_out_naming_a_file_is_one_line_before_any_work(tiny_store, tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for main, args in ((prediction_error.main, ["--store", tiny_store, "--references", "hold"]),
                       (spectral.main, ["--store", tiny_store]),
                       (closed_loop.main, CLOSED_LOOP)):
        for out in (blocker, blocker / "sub"):
            code, _, err = run_cli(monkeypatch, capsys, main, "cli", *args, "--out", out)
            assert code == 2 and one_line(err) and "file" in err, (main.__module__, out, err)
    assert blocker.read_text() == "x"


def test_closed_loop_unreachable_scheduler_deletes_nothing(tmp_path, monkeypatch, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "cl"
    (out / "cells").mkdir(parents=True)
    (out / "cells" / "kept.json").write_text("{}")
    code, _, err = run_cli(monkeypatch, capsys, closed_loop.main, "closed_loop", *CLOSED_LOOP, "--out", out,
                           "--overwrite", "--scheduler", f"tcp://127.0.0.1:{closed_port()}")
    assert code == 2 and "no Dask scheduler answers" in err and one_line(err), err
    assert (out / "cells" / "kept.json").exists()


def test_closed_loop_ctrl_c_is_one_line_and_keeps_finished_cells(tmp_path, monkeypatch, capsys):
    run_cell, calls = closed_loop.run_cell, [0]

    def interrupted(cell):
        calls[0] += 1
        if calls[0] == 2:
            raise KeyboardInterrupt
        return run_cell(cell)

    monkeypatch.setattr(closed_loop, "run_cell", interrupted)
    out = tmp_path / "cl"
    code, _, err = run_cli(monkeypatch, capsys, closed_loop.main, "closed_loop", *CLOSED_LOOP, "--out", out)
    assert code == 130 and "Traceback" not in err
    assert err.strip().splitlines()[-1] == (f"interrupted: kept 1 finished cells in {out / 'cells'}; "
                                            "rerun the same command to run only the others")
