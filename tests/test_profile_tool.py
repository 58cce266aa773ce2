"""``tools/profile_kernel.py``'s own logic: the stages it reads from a kernel's comments, and
the mapping of code offsets to source lines through an object file's line table (checked on
an object that gcc compiles here, with a function at a line known in advance)."""

from __future__ import annotations

import collections
import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("profile_tool", ROOT / "tools" / "profile_kernel.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)
    spec.loader.exec_module(module)
    return module


def test_a_full_line_comment_starts_a_stage(tmp_path):
    source = tmp_path / "k.py"
    source.write_text("import math\n"            # 1
                      "\n"                       # 2
                      "# --- links, eq. (11)\n"  # 3
                      "x = 1  # not a stage\n"   # 4
                      "    # sensing\n"          # 5
                      "#\n"                      # 6: too short to name a stage
                      "y = 2\n")                 # 7
    assert _tool()._stages(source) == [(1, "(module)"), (3, "links"), (5, "sensing")]


@pytest.mark.skipif(not all(shutil.which(t) for t in ("gcc", "nm", "objdump", "addr2line")),
                    reason="needs gcc and binutils")
def test_offsets_map_to_the_lines_of_the_object_files_line_table(tmp_path):
    tool = _tool()
    c = tmp_path / "two.c"
    c.write_text("int first(int x) {\n"          # 1
                 "    return x + 1;\n"           # 2
                 "}\n"                           # 3
                 "\n"                            # 4
                 "int second(int x) {\n"         # 5
                 "    return x * 3;\n"           # 6
                 "}\n")                          # 7
    obj = tmp_path / "two.o"
    subprocess.run(["gcc", "-g", "-O0", "-c", str(c), "-o", str(obj)], check=True)
    syms = tool._symbols(obj)
    assert set(syms) >= {"first", "second"} and syms["first"][0] + syms["first"][1] <= syms["second"][0]
    assert tool._code_section(obj) == ".text"
    lines = tool._lines(obj, collections.Counter({syms["first"][0]: 3, syms["second"][0]: 5}))
    assert {loc.rsplit("/", 1)[-1]: n for loc, n in lines.items()} == {"two.c:1": 3, "two.c:5": 5}
