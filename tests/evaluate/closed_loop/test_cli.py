"""``python -m evaluate.closed_loop`` end to end with tiny trained models: outputs, resumption,
the tawm-paper protocol through the CLI, and one-line refusals of bad input."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from evaluate.closed_loop.cli import ClosedLoopConfig, run
from evaluate.closed_loop.report import COLUMNS, stratified_mean_ci
from tawm_data.common.errors import UserError
from tawm_models.planner import MPPIConfig
from tests.conftest import TINY_SPLIT

SMALL_MPPI = MPPIConfig(iterations=2, num_samples=32, num_elites=4, num_pi_trajs=4)
MPPI_ARGS = ["--mppi.iterations", "2", "--mppi.num-samples", "32", "--mppi.num-elites", "4", "--mppi.num-pi-trajs", "4"]


@pytest.fixture(scope="module")
def runs(tiny_store, tmp_path_factory):
    """A time-aware and a fixed-Δt model, trained for two updates by the trainer's Python API."""
    from tawm_models.config import DtConfig, ModelConfig, TrainConfig
    from tawm_models.train import train

    arch = ModelConfig(enc_dim=32, mlp_dim=32, latent_dim=16, num_enc_layers=2, num_q=2)
    out = {}
    for kind in ("tawm", "fixed"):
        folder = tmp_path_factory.mktemp("runs") / kind
        # the fixed model at 12.5 ms: the tiny store's training episodes have no 25 ms sequences
        train(TrainConfig(model=kind, store=tiny_store, out=folder, updates=2, batch_size=16, checkpoint_every=2,
                          val_batches=1, progress=False, threads=1, arch=arch, dt=DtConfig(fixed=0.0125),
                          **TINY_SPLIT))
        out[kind] = folder
    return out


def _config(runs, out, **kw) -> ClosedLoopConfig:
    base = dict(models=[str(runs["tawm"]), f"fixed={runs['fixed']}"], dt_grid=["5ms", "25ms"], episodes=2,
                episode_length=0.1, mppi=SMALL_MPPI, plan_dt=[0.025], out=out, progress=False, device="cpu")
    return ClosedLoopConfig(**{**base, **kw})


def test_run_writes_every_output_and_resumes_without_rerunning(runs, tmp_path):
    out = tmp_path / "cl"
    paths = run(_config(runs, out))
    table = pd.read_parquet(paths["parquet"])
    assert list(table.columns) == COLUMNS
    assert set(table.controller) == {"expert", "random", "policy tawm-euler", "mppi tawm-euler",
                                     "mppi tawm-euler plan 25ms", "policy fixed", "mppi fixed (direct)",
                                     "mppi fixed (adjusted)"}
    rates = table[table.metric.str.startswith("success")]
    assert rates.value.between(0, 1).all() and (rates.ci_low <= rates.value).all() and (rates.value <= rates.ci_high).all()
    assert (table[table.metric == "plan_latency_ms"].value > 0).all()
    episodes = pd.read_parquet(paths["episodes_parquet"])
    assert np.allclose(episodes.sim_s, episodes.steps * episodes.dt_ms / 1e3)
    assert set(episodes.steps) == {20, 4}  # 0.1 s at 5 ms and 25 ms
    # At 5 ms the adjusted mode applies the 12.5 ms model once per step: the direct mode's episodes.
    five = episodes[episodes.dt_ms == 5.0].set_index(["controller", "episode"])["return"]
    assert five["mppi fixed (adjusted)"].equals(five["mppi fixed (direct)"])
    for key in ("figure", "summary", "provenance", "csv", "episodes_csv"):
        assert paths[key].stat().st_size > 0
    assert "Success at the last step" in paths["summary"].read_text()

    cells = sorted((out / "cells").glob("*.json"))
    stamps = {p: p.stat().st_mtime_ns for p in cells}
    again = run(_config(runs, out))
    assert again["skipped"] == len(cells) and all(p.stat().st_mtime_ns == stamps[p] for p in cells)
    victim = next(p for p in cells if "mppi-tawm-euler_" in p.name)
    victim.unlink()
    third = run(_config(runs, out))
    assert third["skipped"] == len(cells) - 1 and victim.exists()
    rerun = pd.read_parquet(third["episodes_parquet"]).drop(columns="latency_ms")
    assert rerun.equals(episodes.drop(columns="latency_ms"))  # the rerun cell has the same episodes


def test_cli_runs_the_tawm_paper_protocol(runs, tmp_path):
    out = tmp_path / "paper"
    res = subprocess.run([sys.executable, "-m", "evaluate.closed_loop", "--models", f"tawm={runs['tawm']}",
                          "--protocol", "tawm-paper", "--paper-steps", "3", "--dt-grid", "1ms", "2.5ms", "--episodes", "2",
                          "--controllers", "mppi", "expert", *MPPI_ARGS, "--device", "cpu", "--out", str(out),
                          "--no-progress"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "table:" in res.stdout
    episodes = pd.read_parquet(out / "episodes.parquet")
    assert set(episodes.controller) == {"mppi tawm", "expert"} and (episodes.protocol == "tawm-paper").all()
    assert np.allclose(episodes.dt_ms, 10 * episodes.paper_dt_ms)  # the model's Δt is the control period
    assert np.allclose(episodes.sim_s, 3 * episodes.dt_ms / 1e3) and (episodes.steps == 3).all()


def test_bare_numbers_are_refused_in_one_line(tmp_path):
    out = tmp_path / "x"
    res = subprocess.run([sys.executable, "-m", "evaluate.closed_loop", "--dt-grid", "5", "--out", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "needs a unit" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("change,message", [
    (dict(dt_grid=["0.7ms"]), "not a whole multiple"),
    (dict(models=["/nonexistent/run"]), "not found"),
    (dict(tasks=["sweep-into-v3"]), "not among --tasks"),
    (dict(episodes=0), "--episodes"),
    (dict(dt_grid=["200ms"]), "longer than --episode-length"),
    (dict(protocol="tawm-paper", dt_grid=["1.234ms"]), "multiple of 0.01ms"),
    (dict(decisions=-1), "--decisions"),
    (dict(paper_previous_frame="agent-step"), "applies to --protocol tawm-paper"),
])
def test_bad_input_is_a_user_error_and_writes_nothing(runs, tmp_path, change, message):
    out = tmp_path / "bad"
    with pytest.raises(UserError, match=message):
        run(_config(runs, out, **change))
    assert not out.exists()


def test_stratified_interval_weights_seeds_equally_and_brackets_the_value():
    a, b = np.array([0.0, 1.0, 0.0, 1.0, 1.0, 1.0]), np.array([5.0, 6.0])
    value, lo, hi = stratified_mean_ci([a, b])
    assert value == pytest.approx((a.mean() + b.mean()) / 2)
    assert lo < value < hi
    assert stratified_mean_ci([np.ones(4), np.ones(3)]) == (1.0, 1.0, 1.0)


def test_cells_on_a_dask_cluster_give_the_same_episodes(runs, tmp_path):
    distributed = pytest.importorskip("distributed")
    kw = dict(dt_grid=["25ms"], controllers=["policy", "expert", "random"], plan_dt=[])
    local = pd.read_parquet(run(_config(runs, tmp_path / "local", **kw))["episodes_parquet"])
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        remote = run(_config(runs, tmp_path / "dask", scheduler=cluster.scheduler_address, **kw))
    remote = pd.read_parquet(remote["episodes_parquet"])
    assert len(local) == 8 and remote.drop(columns="latency_ms").equals(local.drop(columns="latency_ms"))


def test_episodes_in_decisions_last_that_many_periods_but_never_less_than_the_episode_length():
    from evaluate.closed_loop.plan import plan_cells

    cfg = ClosedLoopConfig(dt_grid=["5ms", "25ms"], controllers=["expert"], episode_length=0.1, decisions=8,
                           episodes=1, progress=False)
    lengths = {round(c.dt * 1e3, 6): c.episode_length for c in plan_cells(cfg).cells}
    assert lengths == {5.0: 0.1, 25.0: pytest.approx(0.2)}  # 8 x 5 ms is under 0.1 s; 8 x 25 ms is not
    same = plan_cells(ClosedLoopConfig(dt_grid=["5ms"], controllers=["expert"], episode_length=0.1, episodes=1,
                                       progress=False)).cells[0]
    assert same.cell_id == next(c for c in plan_cells(cfg).cells if c.dt == 0.005).cell_id  # ids keep their meaning


def test_the_stores_previous_frame_under_tawm_paper_is_a_new_cell_and_the_default_keeps_its_id():
    from evaluate.closed_loop.plan import plan_cells

    kw = dict(protocol="tawm-paper", dt_grid=["2.5ms"], controllers=["expert"], episodes=1, progress=False)
    metaworld = plan_cells(ClosedLoopConfig(**kw)).cells[0]
    stores = plan_cells(ClosedLoopConfig(**kw, paper_previous_frame="agent-step")).cells[0]
    assert "previous_frame" not in metaworld.identity() and stores.cell_id != metaworld.cell_id
    assert stores.env_kwargs()["previous_frame"] == "agent-step"
