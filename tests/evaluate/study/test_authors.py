"""The authors' per-task logs: the committed table is what their repository's files give, and
its means over their nine tasks are the paper's reference row."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from evaluate.closed_loop.report import PAPER_REFERENCE
from evaluate.study import authors
from evaluate.study.profiles import DEFAULT, PAPER_TASKS

MIRROR = Path("/work/.mirror/edm-wang+TAWM/repo")


def test_the_nine_task_euler_mean_is_the_papers_row_and_our_tasks_differ():
    dts = tuple(float(d) for d in PAPER_REFERENCE["authors: time-aware Euler"])
    nine, tasks = authors.reference(PAPER_TASKS, dts)
    assert tasks == sorted(PAPER_TASKS)
    got = [round(nine["authors: time-aware Euler"][d], 2) for d in dts]
    assert got == list(PAPER_REFERENCE["authors: time-aware Euler"].values())
    ours, tasks = authors.reference(DEFAULT.tasks, dts)
    assert tasks == sorted(DEFAULT.tasks)
    assert ours["authors: fixed-Δt baseline"][20.0] < nine["authors: fixed-Δt baseline"][20.0]


def test_a_task_they_did_not_log_is_left_out_and_named():
    _, tasks = authors.reference(("lever-pull-v3", "no-such-task-v3"), (1.0,))
    assert tasks == ["lever-pull-v3"]


@pytest.mark.skipif(not MIRROR.exists(), reason="no copy of edm-wang/TAWM here")
def test_the_committed_table_is_what_their_files_give():
    built = authors.build(MIRROR, DEFAULT.tasks).set_index(["model", "task", "paper_dt_ms"]).sort_index()
    logs = authors.logs()
    committed = logs[logs.task.isin(DEFAULT.tasks)].set_index(["model", "task", "paper_dt_ms"]).sort_index()
    assert np.allclose(built.success, committed.success, atol=1e-4)
    assert (built.episodes == committed.episodes).all()


def test_the_wide_table_aligns_every_column_alike_where_some_cells_are_missing():
    import pandas as pd

    from evaluate.study import sections

    rows = [{"model": "m", "paper_dt_ms": d, "authors_our_tasks": 0.9, "authors_nine_tasks": 0.8,
             "ours": x, "ours_any_step": x} for d, x in ((1.0, None), (2.5, 0.0))]
    md = sections.paper_wide(pd.DataFrame(rows))
    rule = md.splitlines()[1]
    assert rule.count("---:") == 0 and "1 ms (10 ms)" in md and "2.5 ms (25 ms)" in md  # no numeric column
    assert "| —" in md and "| 0.0 " in md
