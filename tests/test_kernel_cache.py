"""numba's disk cache and the kernels that compile in another module's helpers.

numba checks a cached function against a hash of its own source file only: a kernel that
inlines ``reformation.sim._kernel.sign_push`` keeps the old machine code after ``_kernel.py``
changes unless its own file changes too (shown in ``tests/test_mutate_tool.py``). A cache
folder survives an upgrade (pip does not know the files numba writes), so every compiled
module that imports another one carries a line with a hash of that module's source; this
test fails, naming the line to write, when the line is stale."""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"


def _dependents():
    spec = importlib.util.spec_from_file_location("mutate_tool_cache", ROOT / "tools" / "mutate.py")
    tool = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, tool)
    spec.loader.exec_module(tool)
    root = SRC / "reformation"
    for path in sorted(root.rglob("*.py")):
        if "njit" in path.read_text():
            rel = path.relative_to(root).as_posix()
            for dependent in tool.numba_dependents(SRC, rel):
                yield rel, path, dependent


def stamp_line(rel: str, path: Path) -> str:
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    dotted = "reformation." + rel[:-3].replace("/", ".")
    return f"# numba cache: compiled with {dotted} sha256 {digest}"


def test_there_are_such_kernels():
    # read from the sources: the swarm kernel and the deadlock rule import _kernel's helpers
    pairs = {(rel, dep.name) for rel, _, dep in _dependents()}
    assert {("sim/_kernel.py", "_swarm_kernel.py"), ("sim/_kernel.py", "_deadlock_kernel.py")} <= pairs


def test_every_kernel_names_the_source_it_was_compiled_with():
    stale = []
    for rel, path, dependent in _dependents():
        line = stamp_line(rel, path)
        if line not in dependent.read_text().splitlines():
            stale.append(f"{dependent.relative_to(ROOT)}: write the line '{line}' (replacing the old one)")
    assert not stale, "\n".join(stale)
