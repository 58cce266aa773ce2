"""``tools/mutate.py``'s handling of numba's disk cache: a mutant of a compiled helper must reach
the kernels of other modules that inline it (numba checks a cached function against its own
source file only, so without a change there the kernel keeps the helper's old code)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("mutate_tool", ROOT / "tools" / "mutate.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)          # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _tree(tmp_path, files):
    root = tmp_path / "src" / "reformation"
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    return tmp_path / "src"


def test_the_kernels_that_inline_the_compiled_engines_helpers():
    # read from the sources: these files say `from reformation.sim._kernel import ...` and use njit
    got = _tool().numba_dependents(ROOT / "src", "sim/_kernel.py")
    assert [p.relative_to(ROOT / "src" / "reformation").as_posix() for p in got] == [
        "sim/_deadlock_kernel.py", "sim/_lanes.py", "sim/_swarm_kernel.py"]


def test_dependents_are_transitive_and_compiled_only(tmp_path):
    src = _tree(tmp_path, {
        "__init__.py": "",
        "a.py": "from numba import njit\n",
        "b.py": "from numba import njit\nfrom reformation.a import f\n",          # imports a
        "c.py": "from numba import njit\nfrom reformation import b as B\n",         # imports b
        "d.py": "from reformation.a import f\n",                                    # no numba: no cache
        "e.py": "from numba import njit\nfrom reformation.ab import g\n",           # another module
    })
    got = _tool().numba_dependents(src, "a.py")
    assert [p.name for p in got] == ["b.py", "c.py"]


def test_a_restamped_kernel_sees_its_helpers_new_code(tmp_path):
    """Two modules, a helper and a kernel that calls it, cached on disk: after the helper's file
    changes, the kernel gives the new value once its own file is restamped (without it, numba
    0.68 loads the kernel compiled with the old helper: 11), and again after a second change."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    helper = pkg / "helper.py"
    helper.write_text("from numba import njit\n\n@njit(cache=True)\ndef f():\n    return 1\n")
    (pkg / "kernel.py").write_text("from numba import njit\nfrom pkg.helper import f\n\n"
                                   "@njit(cache=True)\ndef g():\n    return f() + 10\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(tmp_path),
           "PYTHONDONTWRITEBYTECODE": "1"}

    def run():
        out = subprocess.run([sys.executable, "-c", "from pkg.kernel import g; print(g())"], env=env,
                             capture_output=True, text=True, check=True)
        return int(out.stdout.split()[-1])

    assert run() == 11
    helper.write_text("from numba import njit\n\n@njit(cache=True)\ndef f():\n    return 2\n")
    tool = _tool()
    tool.restamp([pkg / "kernel.py"])
    assert run() == 12
    helper.write_text("from numba import njit\n\n@njit(cache=True)\ndef f():\n    return 3\n")
    tool.restamp([pkg / "kernel.py"])
    assert run() == 13
    assert (pkg / "kernel.py").read_text().count("restamp") == 1          # one marker line, replaced
