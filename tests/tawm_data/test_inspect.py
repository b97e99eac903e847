"""python -m tawm_data.inspect: counts checked against a brute-force count over data/hold."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import zarr

from tawm_data import inspect as insp
from tawm_data.storage.store import Store
from tests.conftest import run_cli as run_cli_in_process


def run_cli(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    return run_cli_in_process(monkeypatch, capsys, insp.main, "tawm_data.inspect", *args)


def brute_force_sequences(store: Store, k: int, steps: int) -> int:
    """Starts i such that each of ``steps`` blocks of k physics steps lies in one hold (a loop)."""
    hold = store.data("hold")
    n, total = len(hold), 0
    for i in range(n - steps * k + 1):
        blocks = [hold[i + j * k : i + (j + 1) * k] for j in range(steps)]
        total += all(b[0] >= 0 and np.all(b == b[0]) for b in blocks)
    return total


def test_json_counts_match_brute_force(tiny_store: Path, monkeypatch, capsys) -> None:
    code, out, _ = run_cli(monkeypatch, capsys, tiny_store, "--json", "--dt", "1ms", "10ms", "0.75ms")
    assert code == 0
    report = json.loads(out)
    store = Store(tiny_store)
    assert report["task"] == "lever-pull-v3" and report["physics_dt_ms"] == 0.5
    assert report["rows"] == store.n_rows and report["episodes"]["count"] == store.n_episodes
    assert report["dt_skipped"] == ["0.75ms"]  # 0.75 ms is not a multiple of h = 0.5 ms
    assert [r["dt_ms"] for r in report["dt"]] == [1.0, 10.0]
    for row in report["dt"]:
        assert row["transitions"] == brute_force_sequences(store, row["k"], 1)
        assert row["sequences"] == brute_force_sequences(store, row["k"], 3)  # L = 4 observations
    assert report["integrity"] == {"ok": True, "problems": []}
    assert report["versions"] == store.attrs["versions"]
    policy = [str(p) for p in store.meta("policy")]
    assert {p: v["episodes"] for p, v in report["episodes"]["policy"].items()} == {p: policy.count(p) for p in set(policy)}
    assert sum(v["success"] for v in report["episodes"]["policy"].values()) == int(store.meta("success").sum())


def test_table_has_default_grid_and_length(tiny_store: Path, monkeypatch, capsys) -> None:
    code, out, _ = run_cli(monkeypatch, capsys, tiny_store, "--length", "2")
    assert code == 0
    assert "lever-pull-v3" in out and "h = 0.5 ms" in out and "integrity OK" in out
    assert "sequences (L=2 obs, 1 steps)" in out
    dt_part = out.split("transitions per chain length")[0]
    table = [line.split() for line in dt_part.splitlines() if line[:8].strip().replace(".", "").isdigit()]
    assert [float(r[0]) for r in table] == [0.5, 1, 2.5, 5, 10, 12.5, 20, 25, 30, 50]  # 25 ms: the fixed-Δt baseline
    assert all(r[2] == r[3] for r in table)  # sequences of 2 observations are transitions


def test_chain_lengths_per_dt_add_up_to_the_exact_transitions(tiny_store: Path, monkeypatch, capsys) -> None:
    from tawm_data.resampling.chains import chains, whole_episodes
    from tawm_data.resampling.resample import Dataset

    code, out, _ = run_cli(monkeypatch, capsys, tiny_store, "--json")
    report = json.loads(out)
    ds = Dataset(Store(tiny_store))
    for counts, chain in zip(report["dt"], report["chains"], strict=True):
        assert chain["dt_ms"] == counts["dt_ms"] and chain["transitions"] == counts["transitions"]
        bins = [v for key, v in chain.items() if key.startswith("in_chains_")]
        assert sum(bins) == counts["transitions"]
        steps = chains(ds, counts["k"])[1]
        assert chain["in_chains_1"] == int((steps == 1).sum()) and chain["chains"] == len(steps)
        assert chain["episode_loader_keeps"] == counts["transitions"] - chain["chains"]
        assert chain["in_whole_episodes"] == int(whole_episodes(ds, counts["k"])[1].sum())
        assert chain["whole_pct"] == round(100 * chain["in_whole_episodes"] / chain["transitions"], 1)
    # At Δt = h every recorded episode is one chain from its reset to its end.
    assert report["chains"][0]["whole_episodes"] == Store(tiny_store).n_episodes
    assert report["chains"][0]["whole_pct"] == 100.0


def test_where_most_chains_are_one_step_it_names_the_fixed_rate_recipe(tiny_store: Path, monkeypatch, capsys) -> None:
    code, out, _ = run_cli(monkeypatch, capsys, tiny_store, "--json", "--dt", "0.5ms", "25ms")
    report = json.loads(out)
    h, at25 = report["chains"]
    assert 2 * at25["in_chains_1"] > at25["chains"] and h["in_chains_1"] == 0  # the default schedule's 25 ms
    assert len(report["advice"]) == 1 and "--schedule fixed --max-hold 25ms" in report["advice"][0]
    assert "--shape episodes" in report["advice"][0]
    _, text, _ = run_cli(monkeypatch, capsys, tiny_store, "--dt", "25ms")
    assert report["advice"][0] in text


def test_a_fixed_rate_store_is_whole_episodes_at_its_period(tmp_path: Path, monkeypatch, capsys) -> None:
    from tests.conftest import record_store

    store = record_store(tmp_path / "fixed.zarr", episodes=2, length=0.25, schedule="fixed", max_hold=0.025)
    capsys.readouterr()  # the recorder's summary
    code, out, _ = run_cli(monkeypatch, capsys, store, "--json", "--dt", "12.5ms", "25ms")
    report = json.loads(out)
    assert code == 0 and report["advice"] == []
    at12, at25 = report["chains"]
    assert (at12["whole_episodes"], at25["whole_episodes"], at25["whole_pct"]) == (2, 2, 100.0)
    # At 12.5 ms the phases off the 25 ms grid are one-step chains: the whole episodes hold the rest.
    assert at12["in_whole_episodes"] == 2 * 20 and at12["in_chains_1"] == at12["transitions"] - 40


def test_corrupted_store_reports_fail(tiny_store: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    bad = tmp_path / "bad.zarr"
    shutil.copytree(tiny_store, bad)
    zarr.open_group(str(bad), mode="r+")["data/reward"][3] = 123.0
    code, out, _ = run_cli(monkeypatch, capsys, bad, "--json")
    report = json.loads(out)
    assert code == 1 and report["integrity"]["ok"] is False  # a script sees the verdict
    assert any("data/reward" in p for p in report["integrity"]["problems"])
    code, text, _ = run_cli(monkeypatch, capsys, bad)
    assert code == 1 and "integrity FAIL" in text


@pytest.mark.parametrize("args, words", [
    (["{missing}"], "does not exist"),
    (["{store}", "--length", "1"], "too short"),
    (["{store}", "--dt", "10"], "needs a unit"),
])
def test_bad_input_one_line(args, words, tiny_store: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    argv = [a.format(missing=tmp_path / "nope.zarr", store=tiny_store) for a in args]
    code, out, err = run_cli(monkeypatch, capsys, *argv)
    assert code == 2 and out == "" and words in err and len(err.strip().splitlines()) == 1

