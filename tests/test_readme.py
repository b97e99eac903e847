"""The README's commands keep working: every `python -m` command parses with its CLI's own
arguments, every script it names exists, and its Python snippets import what they use."""

from __future__ import annotations

import ast
import re
import runpy
import shlex
import sys
from pathlib import Path

import pytest
import tyro

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md"]


def _blocks(text: str, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def _commands(path: Path) -> list[list[str]]:
    """Each shell command of the file's bash blocks, continuation lines joined, comments dropped."""
    out = []
    for block in _blocks(path.read_text(), "bash"):
        for line in block.replace("\\\n", " ").splitlines():
            words = shlex.split(line, comments=True)
            if words:
                out.append(words)
    return out


COMMANDS = [(p.name, c) for p in DOCS for c in _commands(p)]


class _Parsed(BaseException):
    """Raised after the CLI's arguments parsed, before it runs anything."""


def test_the_readme_names_commands_to_check():
    modules = {c[2] for _, c in COMMANDS if c[:2] == [".venv/bin/python", "-m"]}
    assert {"tawm_data.collect", "tawm_models.train", "evaluate.study"} <= modules


@pytest.mark.parametrize(("doc", "words"), COMMANDS, ids=[" ".join(c)[:60] for _, c in COMMANDS])
def test_each_command_parses_or_names_a_script_that_exists(doc, words, monkeypatch):
    if words[0] == "bash":
        assert (ROOT / words[1]).is_file(), f"{doc} runs {words[1]}, which does not exist"
        return
    assert words[:2] == [".venv/bin/python", "-m"], f"{doc}: unexpected command {' '.join(words)}"
    real = tyro.cli

    def parse_only(cls, *args, **kwargs):
        real(cls, *args, args=words[3:], **{k: v for k, v in kwargs.items() if k != "args"})
        raise _Parsed

    monkeypatch.setattr(tyro, "cli", parse_only)
    monkeypatch.setattr(sys, "argv", [words[2], *words[3:]])
    with pytest.raises(_Parsed):
        runpy.run_module(words[2], run_name="__main__", alter_sys=True)


@pytest.mark.parametrize("doc", DOCS, ids=[p.name for p in DOCS])
def test_python_snippets_compile_and_their_imports_resolve(doc):
    for block in _blocks(doc.read_text(), "python"):
        tree = ast.parse(block)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module.split(".")[0] in ("tawm_data", "tawm_models", "evaluate"):
                module = __import__(node.module, fromlist=[a.name for a in node.names])
                for alias in node.names:
                    assert hasattr(module, alias.name), f"{doc.name}: {node.module} has no {alias.name}"
