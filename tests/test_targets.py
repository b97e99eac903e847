"""scripts/targets.py and scripts/learning_curve.py: targets printed with a verdict (nothing absent is
called met); held-out losses listed per run and checkpoint."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

from tawm_models.config import ModelConfig, TrainConfig
from tawm_models.train import train
from tests.conftest import TINY_SPLIT

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "targets.py"


@pytest.fixture(scope="module")
def runs(small_store, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    arch = ModelConfig(enc_dim=32, mlp_dim=32, latent_dim=16, num_q=2)
    for kind in ("tawm", "fixed"):
        train(TrainConfig(model=kind, store=small_store, out=out / kind, updates=2, batch_size=8, checkpoint_every=2,
                          val_batches=1, progress=False, threads=1, arch=arch, **TINY_SPLIT))
    return out


def test_targets_without_tables_are_not_measured_and_latent_skill_is_computed(runs, small_store, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["targets.py", "--tawm", str(runs / "tawm"), "--fixed", str(runs / "fixed")])
    runpy.run_path(str(SCRIPT), run_name="__main__")
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 4 and not any(line.lstrip().startswith("met") for line in lines[1:])
    assert "latent skill" in lines[0] and "5ms:" in lines[0]
    assert all(line.lstrip().startswith("not measured") for line in lines[1:])
    # --store names the store when the checkpoint's recorded path does not resolve from here
    monkeypatch.chdir(runs)
    monkeypatch.setattr(sys, "argv", ["targets.py", "--tawm", str(runs / "tawm"), "--fixed", str(runs / "fixed"),
                                      "--store", str(small_store)])
    runpy.run_path(str(SCRIPT), run_name="__main__")
    assert capsys.readouterr().out.strip().splitlines()[0] == lines[0]


def test_learning_curve_lists_held_out_losses_per_run_and_checkpoint(runs, monkeypatch, capsys):
    script = SCRIPT.with_name("learning_curve.py")
    monkeypatch.setattr(sys, "argv", ["learning_curve.py", str(runs / "tawm"), str(runs / "fixed")])
    runpy.run_path(str(script), run_name="__main__")
    lines = capsys.readouterr().out.strip().splitlines()
    assert "model_loss" in lines[0] and "train_episodes" in lines[0]
    assert len(lines) == 1 + 2 * 2 and {line.split()[0] for line in lines[1:]} == {"tawm", "fixed"}  # updates 0, 2


def test_figures_compared_at_one_dt_and_horizon_come_from_one_table(tmp_path):
    # A longer --horizon run scores other (fewer) windows: a model's lower error there must not be
    # set against the other model's error on the first table's windows.
    import pandas as pd

    targets = runpy.run_path(str(SCRIPT))
    rows = lambda tawm, fixed: pd.DataFrame({  # noqa: E731
        "model": ["tawm", "fixed"], "kind": ["tawm", "fixed"], "mode": ["", ""], "dt_ms": [25.0, 25.0],
        "horizon": [10, 10], "metric": ["frame_rmse"] * 2, "group": ["overall"] * 2, "value": [tawm, fixed]})
    for name, (t, f) in {"main": (0.30, 0.26), "long": (0.37, 0.20)}.items():
        (tmp_path / name).mkdir()
        rows(t, f).to_csv(tmp_path / name / "prediction_error.csv", index=False)
    df = targets["_frame"]([tmp_path / "main", tmp_path / "long"])
    t, f = (targets["_at"](df, 25.0, 10, model=m) for m in ("tawm", "fixed"))
    assert (t, f) == (0.30, 0.26)


def test_closed_loop_targets_count_the_named_model_and_cells_where_the_expert_succeeds(tmp_path):
    import pandas as pd

    targets = runpy.run_path(str(SCRIPT))
    rows = []
    for dt, expert in ((10.0, 1.0), (25.0, 0.95), (50.0, 0.5)):  # 50 ms: no ceiling, not counted
        rows.append({"kind": "expert", "model": "", "mode": "", "plan_dt_ms": None, "value": expert})
        for model, value in (("cl", 0.9), ("loss", 0.3)):
            for kind in ("policy", "mppi"):
                rows.append({"kind": kind, "model": model, "mode": "time-aware", "plan_dt_ms": None, "value": value})
        for r in rows[-5:]:
            r.update(task="lever-pull-v3", dt_ms=dt, metric="success_any")
    (tmp_path / "cl").mkdir()
    pd.DataFrame(rows).to_csv(tmp_path / "cl" / "closed_loop.csv", index=False)
    cfg = lambda **kw: targets["TargetsConfig"](tawm=Path("t"), fixed=Path("f"), closed_loop=[tmp_path / "cl"], **kw)  # noqa: E731
    named = targets["closed_loop_targets"](cfg(closed_loop_model="cl"))
    assert all(line.lstrip().startswith("met") and "mean: 0.9000" in line and "50ms" not in line for line in named)
    pooled = targets["closed_loop_targets"](cfg())
    assert all("mean: 0.6000" in line for line in pooled)
    assert pooled[0].lstrip().startswith("missed") and pooled[1].lstrip().startswith("met")
