"""Bad input to ``python -m evaluate.study``: one line naming the problem and the fix, exit code 2,
nothing written."""

from __future__ import annotations

import json

import pytest

from evaluate.study.cli import main
from tests.conftest import run_cli


def _refused(monkeypatch, capsys, *args) -> str:
    code, out, err = run_cli(monkeypatch, capsys, main, "evaluate.study", *args)
    assert code == 2 and out == ""
    assert err.startswith("error: ") and err.strip().count("\n") == 0, err
    return err


def test_unknown_profile(monkeypatch, capsys, tmp_path):
    err = _refused(monkeypatch, capsys, "--profile", "huge", "--out", tmp_path / "out")
    assert "unknown profile 'huge'" in err and "smoke, default, paper" in err
    assert not (tmp_path / "out").exists()


def test_stores_that_cannot_be_recorded(monkeypatch, capsys, tmp_path):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    err = _refused(monkeypatch, capsys, "--profile", "smoke", "--out", tmp_path / "out", "--data", blocker)
    assert "is missing and cannot be recorded" in err and "not a folder; choose another --out" in err
    assert not (tmp_path / "out").exists()


def test_unreachable_scheduler(monkeypatch, capsys, tmp_path):
    pytest.importorskip("distributed")
    err = _refused(monkeypatch, capsys, "--profile", "smoke", "--out", tmp_path / "out", "--scheduler",
                   "tcp://127.0.0.1:9")
    assert "no Dask scheduler answers at tcp://127.0.0.1:9" in err and "drop --scheduler" in err
    assert not (tmp_path / "out").exists()


def test_a_results_folder_of_another_study_version(monkeypatch, capsys, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "study.json").write_text(json.dumps({"study_version": 0, "profile": "smoke"}))
    err = _refused(monkeypatch, capsys, "--profile", "smoke", "--out", out)
    assert "written by study version 0" in err and "another --out" in err
    assert [p.name for p in out.iterdir()] == ["study.json"]


def test_a_folder_that_is_not_a_study(monkeypatch, capsys, tmp_path):
    (tmp_path / "mine.txt").write_text("x")
    err = _refused(monkeypatch, capsys, "--profile", "smoke", "--out", tmp_path)
    assert "is not a study results folder" in err
    assert [p.name for p in tmp_path.iterdir()] == ["mine.txt"]


def test_bad_workers_and_device(monkeypatch, capsys, tmp_path):
    assert "--workers" in _refused(monkeypatch, capsys, "--profile", "smoke", "--out", tmp_path / "o", "--workers", "0")
    assert "unknown device" in _refused(monkeypatch, capsys, "--profile", "smoke", "--out", tmp_path / "o",
                                        "--device", "tpu")
    assert not (tmp_path / "o").exists()


def test_a_record_that_is_not_one_or_of_another_study(monkeypatch, capsys, tmp_path):
    out, data, record = tmp_path / "out", tmp_path / "data", tmp_path / "record"
    record.mkdir()
    args = ("--profile", "smoke", "--out", out, "--data", data, "--restore", record)
    assert "no record.json there" in _refused(monkeypatch, capsys, *args)
    manifest = {"study_version": 0, "profile": "smoke", "out": str(out), "data": str(data), "cells": {}}
    (record / "record.json").write_text(json.dumps(manifest))
    assert "a record of study version 0" in _refused(monkeypatch, capsys, *args)
    from evaluate.study.cells import STUDY_VERSION

    (record / "record.json").write_text(json.dumps({**manifest, "study_version": STUDY_VERSION, "out": "elsewhere"}))
    assert "its cells name --out elsewhere" in _refused(monkeypatch, capsys, *args)
    assert not out.exists() and not data.exists()
