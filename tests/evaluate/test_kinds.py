"""The evaluations name a model's kind only where they print it: no comparison in ``evaluate/``
tests a value against a kind's name or a kind's own planning mode (tawm_models decides those)."""

from __future__ import annotations

import ast
from pathlib import Path

from tawm_models.loaded.planning import HISTORY_MODES
from tawm_models.registry import LEARNERS

ROOT = Path(__file__).resolve().parents[2]
NAMES = set(LEARNERS) | set(HISTORY_MODES)


def _named(node: ast.AST) -> set[str]:
    return {c.value for c in ast.walk(node) if isinstance(c, ast.Constant) and c.value in NAMES}


def kind_tests(source: str) -> list[tuple[int, str]]:
    """(line, name) of every comparison with a kind's name or mode, ``in`` a literal included."""
    return [(node.lineno, name) for node in ast.walk(ast.parse(source)) if isinstance(node, ast.Compare)
            for name in sorted(_named(node))]


def test_the_check_finds_what_it_looks_for():
    assert kind_tests('if m.kind == "mts3": pass\nok = mode in ("x", "mts3-authors")\n') == [
        (1, "mts3"), (2, "mts3-authors")]
    assert kind_tests('label = f"{kind}"\nflags = ("--model", "mts3")\nif cfg.protocol == "tawm-paper": pass\n') == []


def test_no_evaluation_tests_a_models_kind():
    found = {f"{p.relative_to(ROOT)}:{line} {name}" for p in (ROOT / "evaluate").rglob("*.py")
             for line, name in kind_tests(p.read_text())}
    assert found == set()
