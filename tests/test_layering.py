"""Arrows point one way: computation never imports io, report or cli (STYLE.md)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "vibkit"
COMPUTATION = ("dsp", "diagnostics", "model", "compare", "standards")
FORBIDDEN = ("io", "report", "cli")


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:  # relative: resolve against the package path
                parts = path.relative_to(PKG.parent).with_suffix("").parts[: -node.level]
                mod = ".".join((*parts, mod)) if mod else ".".join(parts)
            out.append(mod)
        elif isinstance(node, ast.Import):
            out.extend(a.name for a in node.names)
    return out


@pytest.mark.parametrize("sub", COMPUTATION)
def test_computation_does_not_import_io_report_cli(sub: str) -> None:
    bad = []
    for path in (PKG / sub).rglob("*.py"):
        for mod in _imports(path):
            if any(mod == f"vibkit.{f}" or mod.startswith(f"vibkit.{f}.") for f in FORBIDDEN):
                bad.append(f"{path.relative_to(PKG)} imports {mod}")
            if mod.split(".")[0] == "matplotlib":
                bad.append(f"{path.relative_to(PKG)} imports matplotlib")
    assert not bad, bad


def test_only_cli_prints() -> None:
    bad = []
    for path in PKG.rglob("*.py"):
        if "cli" in path.relative_to(PKG).parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "print":
                bad.append(f"{path.relative_to(PKG)}:{node.lineno}")
    assert not bad, f"print() outside vibkit/cli: {bad}"


def test_compare_stages_import_one_way() -> None:
    """vibkit.compare is a pipeline of stages: no module imports one that imports it back (function-level
    imports included, which hide a circle from Python but not from a reader)."""
    stage = PKG / "compare"
    graph = {p.stem: {m.rsplit(".", 1)[-1] for m in _imports(p) if m.startswith("vibkit.compare.")}
             for p in stage.glob("*.py") if p.stem != "__init__"}
    state: dict[str, int] = {}

    def visit(n: str, path: tuple[str, ...]) -> None:
        if state.get(n) == 2:
            return
        assert state.get(n) != 1, f"import circle: {' -> '.join((*path, n))}"
        state[n] = 1
        for m in sorted(graph.get(n, ())):
            visit(m, (*path, n))
        state[n] = 2

    for n in sorted(graph):
        visit(n, ())
