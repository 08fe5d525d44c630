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


#: Code that runs without motors: studies, the paper's report, identification, the session
#: review, a subject's progress, simulation and their commands (a name is the module and
#: everything below it).
OFFLINE = (
    "aanexo.report",
    "aanexo.study",
    "aanexo.identify",
    "aanexo.runtime.review",
    "aanexo.runtime.prepare",
    "aanexo.runtime.lockstep",
    "aanexo.sim",
    "aanexo.commands.reproduce",
    "aanexo.commands.study",
    "aanexo.commands.identify",
    "aanexo.commands.simulate",
    "aanexo.progress",
    "aanexo.commands.subject",
)
SESSION = "aanexo.runtime.session"


def offline_modules(g: nx.DiGraph) -> list[str]:
    return sorted(n for n in g if any(n == m or n.startswith(m + ".") for m in OFFLINE))


def test_offline_code_does_not_import_the_real_time_session():
    """Studies, reports, identification and the session review take ``prepare`` and
    ``lockstep`` from their own modules: none of them reaches the real-time session module, by
    any import (the imports inside functions too), and a fresh interpreter that imports them and
    every module they reach has not loaded it."""
    import subprocess
    import sys

    g = import_graph()
    roots = offline_modules(g)
    assert {"aanexo.report.experiments", "aanexo.runtime.review"} <= set(roots)
    reached = set(roots).union(*(nx.descendants(g, r) for r in roots))
    paths = {r: nx.shortest_path(g, r, SESSION) for r in roots if nx.has_path(g, r, SESSION)}
    assert not paths, f"offline code imports the session: {paths}"
    code = (
        "import importlib, sys\n"
        f"for name in {sorted(reached)!r}:\n"
        "    importlib.import_module(name)\n"
        f"print({SESSION!r} in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "False", out.stdout + out.stderr
