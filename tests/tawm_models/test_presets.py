"""Named configurations: what each sets, contradictions refused, the authors' store check, README table."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from tawm_data.common.errors import UserError
from tawm_models.checkpoint import load_world_model
from tawm_models.config import DtConfig, LearnerConfig, ModelConfig, TrainConfig
from tawm_models.presets import CONFIGS, _get, apply_config, table
from tawm_models.train import main, train
from tests.conftest import TINY_SPLIT, TINY_SPLIT_ARGS, run_cli
from tests.tawm_models.wm_helpers import TINY, one_thread  # noqa: F401

pytestmark = pytest.mark.usefixtures("one_thread")
README = Path(__file__).resolve().parents[2] / "docs" / "training.md"


def test_every_configuration_sets_existing_fields_and_default_sets_nothing():
    base = TrainConfig()
    assert apply_config(base) == base
    for name, sets in CONFIGS.items():
        cfg = apply_config(TrainConfig(config=name))
        for path, value in sets.items():
            assert _get(cfg, path) == (type(_get(base, path))(value) if isinstance(value, list) else value)
        assert apply_config(cfg) == cfg  # idempotent


def test_authors_and_paper_differ_only_in_the_integrator_and_tdmpc2_is_the_25ms_baseline():
    authors, paper = (apply_config(TrainConfig(config=n)) for n in ("authors", "paper"))
    assert replace(paper, config="authors", arch=replace(paper.arch, integrator="euler")) == authors
    assert paper.arch.integrator == "rk4-paper" and authors.arch.integrator == "euler"
    assert (authors.dt.low, authors.dt.high, authors.dt.curriculum_high) == (0.01, 0.5, [0.2, 0.3])
    assert (authors.arch.dt_input, authors.arch.dt_unit, authors.arch.latent_norm) == ("raw", "paper", "authors")
    assert authors.dt.per == "episode" and authors.dt.sampler == "curriculum"
    tdmpc2 = apply_config(TrainConfig(config="tdmpc2"))
    assert tdmpc2.model == "fixed" and tdmpc2.dt.fixed == 0.025 and tdmpc2.arch.preset == 5


@pytest.mark.parametrize("cfg,message", [
    (TrainConfig(config="paper", arch=ModelConfig(integrator="rk4")),
     "--config paper sets --arch.integrator rk4-paper, which --arch.integrator rk4 contradicts: drop that option, "
     "or use --config default"),
    (TrainConfig(config="tdmpc2", dt=DtConfig(fixed=0.0125)), "--config tdmpc2 sets --dt.fixed 25ms, which --dt.fixed 12.5ms"),
    (TrainConfig(config="authors", learner=LearnerConfig(reward="integrated")), "--learner.reward end"),
    (TrainConfig(config="authors", model="mts3"), "--config authors sets --model tawm, which --model mts3"),
])
def test_a_contradicting_option_is_refused_in_one_line(cfg, message):
    with pytest.raises(UserError, match=message.replace(".", r"\.").replace("-", r"\-")) as err:
        apply_config(cfg)
    assert "\n" not in str(err.value)


def test_the_cli_refuses_an_explicit_value_equal_to_the_project_default(monkeypatch, capsys, tmp_path, tiny_store):
    out = tmp_path / "run"
    for args, what in [(["--config", "tdmpc2", "--model", "tawm"], "--config tdmpc2 sets --model fixed"),
                       (["--config", "authors", "--dt.high=50ms"], "--config authors sets --dt.high 500ms"),
                       (["--config", "authors"], "has exact 3-step sequences only up to")]:
        code, _, err = run_cli(monkeypatch, capsys, main, "train", *args, "--store", tiny_store, "--out", out,
                               "--no-progress", *TINY_SPLIT_ARGS)
        assert code != 0 and what in err and len(err.strip().splitlines()) == 1, err
        assert not out.exists()  # nothing written
    # the store check names the fix: a recording with long holds
    assert "python -m tawm_data.collect" in err and "--max-hold" in err


def test_authors_trains_on_a_long_hold_store_as_the_authors_model(long_hold_store, tmp_path):
    out = tmp_path / "authors"
    cfg = TrainConfig(config="authors", store=long_hold_store, out=out, updates=2, batch_size=16, log_every=1,
                      checkpoint_every=2, progress=False, threads=1, arch=TINY, **TINY_SPLIT)
    train(cfg)
    stored = json.loads((out / "config.json").read_text())
    assert stored["config"] == "authors" and stored["arch"]["dt_unit"] == "paper" and stored["dt"]["high"] == 0.5
    model, info = load_world_model(out, device="cpu")
    assert model.time_aware and model.cfg.latent_norm == "authors" and model.cfg.dt_input == "raw"
    assert info["model"]["dt_train"][0][1] == "loguniform[10ms, 200ms] per episode"


def test_readme_table_lists_what_each_configuration_sets():
    text = README.read_text()
    for name, option, value in table():
        assert any(f"`{name}`" in line and f"`{option} {value}`" in line for line in text.splitlines()), (name, option)


def test_a_configuration_takes_its_named_alternative_and_still_refuses_other_values():
    import tyro

    from tawm_models.config import TrainConfig
    from tawm_models.presets import apply_config, given_flags

    args = ["--config", "authors", "--dt.per", "period"]
    assert apply_config(tyro.cli(TrainConfig, args=args), given_flags(args)).dt.per == "period"
    args = ["--config", "authors", "--dt.per", "sample"]
    with pytest.raises(UserError, match="--dt.per"):
        apply_config(tyro.cli(TrainConfig, args=args), given_flags(args))
