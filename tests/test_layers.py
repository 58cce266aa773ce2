"""The package's layers: imports point down only, and no module imports itself round a cycle.

The contract (``[tool.importlinter]`` in pyproject.toml) lists the layers top-down:
cli > studies > outputs > sim > avoidance | topology > dynamics | metrics > config > core;
``|`` separates independent siblings, which may not import each other either.
"""

import subprocess
import sys
from pathlib import Path

import grimp
import networkx as nx

ROOT = Path(__file__).resolve().parents[1]


def test_layers_contract_holds():
    lint = Path(sys.executable).parent / "lint-imports"          # import-linter's command, beside python
    proc = subprocess.run([str(lint), "--config", str(ROOT / "pyproject.toml"), "--no-cache"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "1 kept, 0 broken" in proc.stdout


def _module_graph() -> nx.DiGraph:
    graph = grimp.build_graph("reformation")
    g = nx.DiGraph()
    for module in graph.modules:
        for imported in graph.find_modules_directly_imported_by(module):
            g.add_edge(module, imported)
    return g


def test_no_import_cycle_between_modules():
    """A package's ``__init__`` re-exporting its submodules is the one allowed back edge: a
    submodule importing its own parent package is a cycle through the ``__init__``."""
    g = _module_graph()
    cycles = list(nx.simple_cycles(g, length_bound=6))
    assert cycles == [], f"import cycles: {cycles[:5]}"


def test_the_cycle_finder_sees_a_cycle():
    g = nx.DiGraph([("a", "b"), ("b", "a")])
    assert list(nx.simple_cycles(g, length_bound=6))
