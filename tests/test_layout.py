"""The package's shape: no import cycle among aanexo's modules (counting the imports inside
functions too), and cli.py only wires the command groups."""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx

import aanexo

ROOT = Path(aanexo.__file__).parent


def module_names() -> dict[str, Path]:
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = list(f.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def import_graph() -> nx.DiGraph:
    mods = module_names()
    g = nx.DiGraph()
    for name, path in mods.items():
        g.add_node(name)
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    pkg = name.split(".") if is_pkg else name.split(".")[:-1]
                    pkg = pkg[: len(pkg) - node.level + 1]
                    base = ".".join(pkg + ([base] if base else []))
                targets = [
                    f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names
                ]
            else:
                continue
            # A package's own __init__ is not an edge: every submodule would "cycle" with it.
            for t in targets:
                if t in mods and t != name and not name.startswith(t + "."):
                    g.add_edge(name, t)
    return g


def test_no_import_cycle_among_the_packages_modules():
    g = import_graph()
    assert g.number_of_nodes() > 30
    assert g.has_edge("aanexo.commands.study", "aanexo.commands._common")
    cycles = list(nx.simple_cycles(g))
    assert cycles == [], cycles


def test_cli_only_wires_the_command_groups():
    text = (ROOT / "cli.py").read_text()
    assert len(text.splitlines()) <= 80
    groups = sorted(p.stem for p in (ROOT / "commands").glob("*.py") if not p.stem.startswith("_"))
    for g in groups:
        assert g in text, f"cli.py does not register commands/{g}.py"
