"""The architecture as a test: packages import one way (evaluate → tawm_models → tawm_data) and no
two modules import each other, directly or around a circle, at module level or inside functions."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("tawm_data", "tawm_models", "evaluate")
RANK = {p: i for i, p in enumerate(PACKAGES)}


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            name = ".".join(f.relative_to(ROOT).with_suffix("").parts)
            mods[name.removesuffix(".__init__")] = f
    return mods


def _imports(mods: dict[str, Path]) -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {m: set() for m in mods}
    for m, f in mods.items():
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            # A module importing its own package (``from pkg import sub``) is not a circle.
            edges[m] |= {n for n in names if n in mods and n != m and not m.startswith(n + ".")}
    return edges


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while (w := stack.pop()) != v:
                comp.append(w)
            comp.append(v)
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def test_packages_import_one_way() -> None:
    edges = _imports(_modules())
    backwards = [(m, n) for m, ns in edges.items() for n in ns
                 if RANK[n.split(".")[0]] > RANK[m.split(".")[0]]]
    assert backwards == []


def test_no_import_circles() -> None:
    assert _cycles(_imports(_modules())) == []


def test_the_checker_sees_a_circle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


BOTTOM = "tawm_data.common"


def _room(module: str) -> str:
    """The room of a tawm_data module: its subpackage, or ``tawm_data`` for the top-level commands."""
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 and (ROOT / "tawm_data" / parts[1]).is_dir() else "tawm_data"


def _room_imports() -> dict[str, set[str]]:
    edges = _imports(_modules())
    rooms: dict[str, set[str]] = {}
    for m, ns in edges.items():
        if m.split(".")[0] == "tawm_data":
            here = rooms.setdefault(_room(m), set())
            here |= {_room(n) for n in ns if n.split(".")[0] == "tawm_data"} - {_room(m)}
    return rooms


def test_tawm_data_has_rooms_and_a_bottom_one() -> None:
    assert {BOTTOM, "tawm_data.storage", "tawm_data.recording", "tawm_data.envs"} <= set(_room_imports())


def test_the_bottom_room_imports_no_other_room() -> None:
    assert _room_imports()[BOTTOM] == set()


def test_no_two_rooms_import_each_other() -> None:
    assert _cycles(_room_imports()) == []
