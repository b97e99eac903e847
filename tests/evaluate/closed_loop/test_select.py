"""``python -m evaluate.closed_loop.select``: every checkpoint scored, the best linked."""

from __future__ import annotations

import os

import pandas as pd
import pytest

from evaluate.closed_loop.select import LINK, SelectConfig, main, score, select
from tawm_data.common.errors import UserError
from tests.conftest import TINY_SPLIT, run_cli


@pytest.fixture(scope="module")
def run_dir(tiny_store, tmp_path_factory):
    from tawm_models.config import DtConfig, ModelConfig, TrainConfig
    from tawm_models.train import train

    folder = tmp_path_factory.mktemp("sel") / "tawm"
    train(TrainConfig(model="tawm", store=tiny_store, out=folder, updates=2, batch_size=16, checkpoint_every=1,
                      val_batches=1, progress=False, threads=1, dt=DtConfig(fixed=0.0125), **TINY_SPLIT,
                      arch=ModelConfig(enc_dim=32, mlp_dim=32, latent_dim=16, num_enc_layers=2, num_q=2)))
    return folder


def test_score_ranks_by_pooled_success_and_breaks_ties_to_the_later_update():
    episodes = pd.DataFrame({"model": ["u500"] * 4 + ["u1000"] * 4 + ["u1500"] * 4,
                             "success_any": [1, 1, 0, 0] + [1, 1, 1, 0] + [1, 0, 1, 0]})
    ranked = score(episodes)
    assert ranked["update"].tolist() == [1000, 1500, 500]
    assert ranked.success.tolist() == [0.75, 0.5, 0.5]
    assert (ranked.ci_low <= ranked.success).all() and (ranked.success <= ranked.ci_high).all()


def test_select_scores_every_checkpoint_and_links_the_best(run_dir):
    got = select(SelectConfig(run=run_dir, episodes=1, dt_grid=["25ms"], episode_length=0.1, progress=False))
    table = pd.read_csv(got["table"])
    assert sorted(table["update"]) == [1, 2]
    best = run_dir / "checkpoints" / f"update_{int(table['update'][0]):08d}.pt"
    assert got["chosen"] == best and os.path.samefile(got["link"], best) and got["link"].name == LINK
    assert (run_dir / "selection" / "provenance.json").exists()


def test_a_folder_without_checkpoints_is_refused_in_one_line(tmp_path, monkeypatch, capsys):
    with pytest.raises(UserError, match="no checkpoints"):
        select(SelectConfig(run=tmp_path))
    code, _, err = run_cli(monkeypatch, capsys, main, "select", "--run", str(tmp_path))
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "selection").exists()
