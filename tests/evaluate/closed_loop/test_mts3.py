"""MTS3 as a planner of ``python -m evaluate.closed_loop`` (MTS3 dynamics, a TD-MPC2 model's
reward, value and policy), the --adjust rule, and the one-line refusals."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from evaluate.closed_loop.cli import ClosedLoopConfig, run
from tawm_data.common.errors import UserError
from tawm_models.planner import MPPIConfig
from tests.conftest import TINY_SPLIT
from tests.tawm_models.mts3_helpers import mts3_cfg

SMALL_MPPI = MPPIConfig(iterations=1, num_samples=16, num_elites=2, num_pi_trajs=2)


@pytest.fixture(scope="module")
def runs(small_store, tmp_path_factory):
    """A tiny MTS3 run at 2.5 ms and a tiny fixed-Δt TD-MPC2 run at 25 ms on the same store."""
    from tawm_models.config import DtConfig, ModelConfig, TrainConfig
    from tawm_models.train import train

    root = tmp_path_factory.mktemp("runs")
    train(mts3_cfg(small_store, root / "mts3"))
    arch = ModelConfig(enc_dim=32, mlp_dim=32, latent_dim=16, num_enc_layers=2, num_q=2)
    train(TrainConfig(model="fixed", store=small_store, out=root / "fixed", updates=2, batch_size=8,
                      checkpoint_every=2, val_batches=0, progress=False, threads=1, arch=arch,
                      dt=DtConfig(fixed=0.0125), **TINY_SPLIT))
    return {"mts3": root / "mts3", "fixed": root / "fixed"}


def _cfg(runs, out, **kw) -> ClosedLoopConfig:
    base = dict(mts3=[f"mts3={runs['mts3']}"], mts3_value=str(runs["fixed"]), dt_grid=["5ms", "12.5ms"], episodes=2,
                episode_length=0.05, mppi=SMALL_MPPI, controllers=["mppi"], out=out, progress=False, device="cpu")
    return ClosedLoopConfig(**{**base, **kw})


def test_mts3_plans_in_closed_loop_with_the_td_mpc2_models_heads(runs, tmp_path):
    paths = run(_cfg(runs, tmp_path / "cl"))
    episodes = pd.read_parquet(paths["episodes_parquet"])
    assert set(episodes.controller) == {"mppi mts3"}
    assert set(episodes.steps) == {10, 4}  # 0.05 s at 5 ms and 12.5 ms: MTS3 applied 2 and 5 times per step
    assert episodes["return"].notna().all()


def test_the_adjusted_rule_reaches_the_fixed_models_planner(runs, tmp_path):
    paths = run(_cfg(runs, tmp_path / "ceil", mts3=[], mts3_value=None, models=[f"fixed={runs['fixed']}"],
                     dt_grid=["20ms"], episode_length=0.04, adjust="ceil"))
    controllers = set(pd.read_parquet(paths["episodes_parquet"]).controller)
    assert controllers == {"mppi fixed (direct)", "mppi fixed (adjusted, ceil)"}


@pytest.mark.parametrize("change,message", [
    (dict(mts3_value=None), "an MTS3 planner needs a TD-MPC2 checkpoint for its reward, value and policy: pass "
                            "--mts3-value PATH"),
    (dict(mts3=[]), "--mts3-value is the TD-MPC2 checkpoint of an MTS3 planner"),
])
def test_an_mts3_planner_without_its_td_mpc2_checkpoint_is_refused_in_one_line(runs, tmp_path, change, message):
    out = tmp_path / "bad"
    with pytest.raises(UserError, match=message.replace("-", r"\-")) as err:
        run(_cfg(runs, out, **change))
    assert "\n" not in str(err.value) and not out.exists()


def test_an_mts3_run_given_as_a_td_mpc2_model_names_the_option(runs, tmp_path):
    with pytest.raises(UserError, match=r"an MTS3 run plans as --mts3 PATH --mts3-value TDMPC2_PATH"):
        run(_cfg(runs, tmp_path / "bad", mts3=[], mts3_value=None, models=[str(runs["mts3"])]))


def test_the_authors_mts3_protocol_warms_up_and_plans_without_policy_trajectories(runs, tmp_path):
    out = tmp_path / "authors"
    paths = run(_cfg(runs, out, protocol="tawm-paper", mts3_protocol="authors", dt_grid=["1ms"], paper_steps=2,
                     episodes=1))
    episodes = pd.read_parquet(paths["episodes_parquet"])
    assert list(episodes.controller) == ["mppi mts3"] and list(episodes.steps) == [2]
    (cell,) = [json.loads(p.read_text())["cell"] for p in (out / "cells").glob("*.json")]
    assert cell["warmup"] == 2 * 3 and cell["mppi"]["num_pi_trajs"] == 0 and cell["controller"]["mode"] == "mts3-authors"
    with pytest.raises(UserError, match="--mts3-protocol authors runs on the authors' stepping: add --protocol tawm-paper"):
        run(_cfg(runs, tmp_path / "bad", mts3_protocol="authors"))
    assert not (tmp_path / "bad").exists()


def test_the_adapter_pairing_leaves_a_cell_and_its_id_as_they_were():
    from types import SimpleNamespace

    from evaluate.closed_loop.cells import Cell
    from evaluate.closed_loop.controllers import ControllerSpec
    from evaluate.closed_loop.paired import paired_cell

    spec = ControllerSpec("mppi", "mts3", "m.pt", "mts3", value_checkpoint="v.pt")
    cell = Cell(spec, "lever-pull-v3", "ours", 0.005, 0, 2, 0.0005, 0.05, 100, SMALL_MPPI, checkpoint_sha256="ab")
    m = SimpleNamespace(window=3)
    adapted = paired_cell(cell, m, SimpleNamespace(mts3_protocol="adapter"))
    assert adapted == cell and adapted.cell_id == cell.cell_id and "warmup" not in adapted.identity()
    authors = paired_cell(cell, m, SimpleNamespace(mts3_protocol="authors"))
    assert (authors.warmup, authors.mppi.num_pi_trajs) == (6, 0) and authors.cell_id != cell.cell_id
