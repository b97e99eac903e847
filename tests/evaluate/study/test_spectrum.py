"""The spectrum's Δt_max beside the control period at which the fixed baseline first does worse."""

from __future__ import annotations

import numpy as np
import pandas as pd

from evaluate.study.cells import Cell
from evaluate.study.profiles import PAPER_REGIME
from evaluate.study.spectrum import first_fall, section, sentence, spectral_rows


def _episodes(success: dict[float, float], n: int = 60, mode: str = "direct") -> pd.DataFrame:
    rows = [{"variant": "fixed-25ms", "task": "lever-pull-v3", "protocol": "ours", "dt_ms": dt, "mode": mode,
             "success_any": i < round(rate * n)} for dt, rate in success.items() for i in range(n)]
    return pd.DataFrame(rows)


SPEC = pd.Series({"dt_max_velocity_ms": 19.6, "ci_low_velocity_ms": 16.8, "ci_high_velocity_ms": 22.1,
                  "dt_max_position_ms": 134.0})


def test_the_fall_is_the_first_longer_period_wholly_below_its_own_interval():
    ep = _episodes({25.0: 0.9, 50.0: 0.85, 100.0: 0.3, 200.0: 0.9})
    assert first_fall(ep, "fixed-25ms", "lever-pull-v3", 25.0) == 100.0
    assert np.isnan(first_fall(_episodes({25.0: 0.9, 50.0: 0.85}), "fixed-25ms", "lever-pull-v3", 25.0))
    assert first_fall(_episodes({50.0: 0.5}), "fixed-25ms", "lever-pull-v3", 25.0) is None
    both = pd.concat([ep, _episodes({100.0: 0.9}, mode="adjusted")])  # the better mode counts
    assert first_fall(both, "fixed-25ms", "lever-pull-v3", 25.0) is not None
    assert first_fall(both, "fixed-25ms", "lever-pull-v3", 25.0) != 100.0


def test_the_sentence_places_the_fall_against_both_recommendations():
    assert "between the two" in sentence("lever-pull-v3", SPEC, 100.0, "fixed-25ms", 25.0)
    assert "beyond both" in sentence("lever-pull-v3", SPEC, 200.0, "fixed-25ms", 25.0)
    assert "no longer period" in sentence("lever-pull-v3", SPEC, float("nan"), "fixed-25ms", 25.0)
    assert "not run at its own" in sentence("lever-pull-v3", SPEC, None, "fixed-25ms", 25.0)
    spectral = pd.DataFrame([{"task": "lever-pull-v3", "fraction": 0.99, **SPEC.to_dict(), "ci_low_position_ms": 120.0,
                              "ci_high_position_ms": 150.0}])
    lines = section(PAPER_REGIME, spectral, _episodes({25.0: 0.9, 50.0: 0.2}))
    assert lines[0].startswith("## Does the spectrum") and any("at 50 ms" in ln for ln in lines)
    assert any(ln.startswith("- sweep-into-v3: no spectrum yet") for ln in lines)


def test_a_restored_spectrum_is_read_from_the_table_the_record_keeps(tmp_path):
    """A restored study has the spectral cell's parquet tables only (its csv copies are left out)."""
    summary = pd.DataFrame([{"task": "lever-pull-v3", "behaviour": "all", "basis": basis, "fraction": 0.99,
                             "dt_max_ms": dt, "dt_max_ci_low_ms": dt - 1, "dt_max_ci_high_ms": dt + 1}
                            for basis, dt in (("position", 134.0), ("velocity", 19.6))])
    summary.to_parquet(tmp_path / "summary.parquet")
    cell = Cell("spectral/lever-pull-v3", "spectral", (), out=str(tmp_path), facts={"task": "lever-pull-v3"})
    rows = spectral_rows([cell], {cell.name: {"status": "reused"}})
    assert rows.loc[0, "dt_max_velocity_ms"] == 19.6 and rows.loc[0, "dt_max_position_ms"] == 134.0
