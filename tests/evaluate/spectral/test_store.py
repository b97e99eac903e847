"""evaluate.spectral on a real recorded store, and its command line."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tyro

from evaluate.spectral import cli as spectral
from evaluate.spectral.config import SpectralConfig
from tawm_data.common.errors import UserError


@pytest.fixture(scope="module")
def tiny_run(tiny_store: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("spectral")
    cfg = SpectralConfig(store=[tiny_store], out=out, bootstrap=40)
    return cfg, spectral.run(cfg)


def test_real_store_gives_a_finite_positive_dt_max(tiny_run):
    cfg, result = tiny_run
    head = spectral.headline(result, cfg)
    assert list(head["task"]) == ["lever-pull-v3"]
    dt_max = head["dt_max_ms"].iloc[0]
    assert np.isfinite(dt_max) and dt_max > 0
    assert head["dt_max_ci_low_ms"].iloc[0] <= dt_max <= head["dt_max_ci_high_ms"].iloc[0]
    assert head["n_episodes"].iloc[0] == 4
    row = head.iloc[0]  # both bases and what sampling at the recommendation costs, side by side
    assert np.isfinite(row.dt_max_position_ms) and 0 <= row.aliased_fraction <= 1 and row.rebuild_nrmse_linear >= 0
    assert row.paper_dt_ms == pytest.approx(row.dt_max_grid_ms / 10)
    groups = result.fmax[(result.fmax["level"] == "group") & (result.fmax["behaviour"] == "all")]
    assert {"hand", "gripper"} <= set(groups["group"])  # the hand and gripper always move
    assert (groups["f_max_hz"] > 0).all()


def test_real_store_tables_figures_and_provenance(tiny_run, tiny_store):
    cfg, result = tiny_run
    for name in spectral.TABLES:
        csv = pd.read_csv(cfg.out / f"{name}.csv")
        assert len(csv) == len(getattr(result, name)) > 0
        assert len(pd.read_parquet(cfg.out / f"{name}.parquet")) == len(csv)
    psd = pd.read_parquet(cfg.out / "psd.parquet")
    assert {"basis", "dim", "freq_hz", "psd", "n_episodes"} <= set(psd.columns)
    # Object 2 of lever-pull is zero padding: no power, no rows.
    assert not psd["dim"].str.startswith("obj2").any()
    for fig in ("psd_lever-pull-v3.png", "aliasing_lever-pull-v3.png", "dt_max.png"):
        assert (cfg.out / fig).stat().st_size > 1000
    prov = json.loads((cfg.out / "provenance.json").read_text())
    assert prov["stores"][0]["path"] == str(tiny_store.resolve())
    assert prov["stores"][0]["task"] == "lever-pull-v3"
    assert prov["config"]["bootstrap"] == 40 and prov["git_commit"]
    assert {"scipy", "numpy", "pandas"} <= set(prov["versions"])
    # h = 0.5 ms divides every default Δt.
    assert prov["dt_grid_ms"]["lever-pull-v3"] == ["0.5ms", "1ms", "2.5ms", "5ms", "10ms", "20ms", "30ms", "50ms"]


def test_aliasing_table_on_real_store_behaves(tiny_run):
    _, result = tiny_run
    a = result.aliasing
    a = a[(a["behaviour"] == "all") & (a["level"] == "group")]
    frac = a[a["metric"] == "aliased_fraction"]
    assert frac[frac["dt_ms"] == 0.5]["value"].max() == 0.0  # Nyquist at h is the top of the spectrum
    assert frac["value"].between(0, 1).all()
    err = a[a["metric"] == "nrmse_linear"].pivot_table(index="dt_ms", columns="group", values="value")
    assert (err.iloc[0] == 0).all() and (err.iloc[-1] > err.iloc[1]).all()  # sampled at h: nothing lost


def test_stores_of_one_task_are_pooled(tiny_store, tmp_path):
    cfg = SpectralConfig(store=[tiny_store, tiny_store], out=tmp_path, bootstrap=5, figures=False,
                         dt_grid=[0.005])
    head = spectral.headline(spectral.run(cfg), cfg)
    assert head["n_episodes"].iloc[0] == 8


def test_no_arguments_without_default_dataset_names_the_recorder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["spectral"])
    with pytest.raises(SystemExit) as exit_info:
        spectral.main()
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "python -m tawm_data.collect" in err


def test_cli_takes_times_with_units_and_refuses_bare_numbers():
    cfg = tyro.cli(SpectralConfig, args=["--dt-grid", "1ms", "0.005s", "--segment", "1.5s"])
    assert cfg.dt_grid == pytest.approx([0.001, 0.005]) and cfg.segment == pytest.approx(1.5)
    with pytest.raises(UserError, match="needs a unit"):
        tyro.cli(SpectralConfig, args=["--dt-grid", "5"])


def test_given_grid_must_fit_h(tiny_store, tmp_path):
    cfg = SpectralConfig(store=[tiny_store], out=tmp_path, dt_grid=[0.00075], figures=False)
    with pytest.raises(UserError, match="not a whole multiple"):
        spectral.run(cfg)


@pytest.mark.parametrize("bad", [{"fractions": [1.2]}, {"relevant_groups": ["wrist"]}, {"bootstrap": 0}])
def test_bad_options_are_user_errors(tmp_path, bad):
    with pytest.raises(UserError):
        spectral.validate(SpectralConfig(out=tmp_path, **bad))
