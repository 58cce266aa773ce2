"""Where a compiled kernel spends its time, by source line: ``perf`` samples mapped through
the kernel's own line table.

numba's JIT code has no symbols that ``perf`` can see (no perf map, no jitdump), so a plain
``perf record`` shows bare addresses. This script runs the kernel in a child process with
numba's line tables on (``NUMBA_DEBUGINFO=1``, with the bounds checks and the longer variable
lifetimes that numba's debug mode adds turned off again, so that the code is close to the one
that ships; it still runs about a fifth slower, so the line table changes some of LLVM's
choices), writes the kernel's object file and the address it was loaded at, and loops the
kernel under ``perf record``. The samples inside the kernel are then mapped to ``file:line``
by ``addr2line`` on that object file and summed per line and per stage (a stage: the lines
below one full-line comment of the kernel's source, up to the next).

    python tools/profile_kernel.py                    # the lane kernel, paper-linear, 15 s
    python tools/profile_kernel.py --kernel scalar --seconds 30 --top 40

Needs ``perf`` (any user may sample their own processes where
``/proc/sys/kernel/perf_event_paranoid`` is 2 or less) and binutils' ``nm``,
``objdump`` and ``addr2line``. A line table of optimised code is approximate: LLVM hoists and merges
instructions across lines, so read the stages, not single lines, and confirm a hot spot by
changing it and timing the kernel (``benchmarks/bench_compiled.py``).
"""

from __future__ import annotations

import argparse
import collections
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KERNELS = {"lanes": ("reformation.sim._lanes", "run_lanes", 1024),
           "scalar": ("reformation.sim._kernel", "run_episodes", 256)}

CHILD = r'''
import os, sys, time
from numba.core import cpu
_finalize = cpu.CPUTargetOptions.finalize
def finalize(self, flags, options):           # line tables, without debug mode's other changes
    _finalize(self, flags, options)
    flags.dbg_extend_lifetimes = False
    flags.boundscheck = False
cpu.CPUTargetOptions.finalize = finalize
import importlib
sys.path.insert(0, {bench!r})
from bench_compiled import RAND
from reformation.config.scenario import load_scenario
from reformation.studies.episodes import episode_starts
from reformation.sim.compiled import simulate_compiled
from reformation.sim.model import build_model, initial_state
module, name, out, batch, seconds, lanes = {module!r}, {name!r}, {out!r}, {batch}, {seconds}, {lanes}
sc = load_scenario("paper-linear", {{"simulation.backend": "compiled"}})
_, positions, specs = episode_starts(sc, range(batch), sc.simulation.seed, RAND)
model = build_model(sc, batch, obstacle_specs=specs)
state = initial_state(model, positions)
simulate_compiled(model, state, None, threads=1, lanes=lanes)            # the compile
(sig, cres), = getattr(importlib.import_module(module), name).overloads.items()
symbol = cres.fndesc.llvm_func_name
address = cres.library.get_pointer_to_function(symbol)
open(os.path.join(out, "kernel.o"), "wb").write(cres.library._get_compiled_object())
open(os.path.join(out, "kernel.txt"), "w").write(f"{{address}}\n{{symbol}}\n")
t0, runs = time.perf_counter(), 0
while time.perf_counter() - t0 < seconds:
    simulate_compiled(model, state, None, threads=1, lanes=lanes)
    runs += 1
print(f"{{runs}} runs of {{batch}} episodes, {{(time.perf_counter() - t0) / runs:.3f}} s each", flush=True)
'''


def _symbols(obj: Path) -> dict[str, tuple[int, int]]:
    """The code symbols of the object file: their offset in its code section and their size."""
    listing = subprocess.run(["nm", "-S", "--defined-only", str(obj)], capture_output=True, text=True,
                             check=True).stdout
    return {p[3]: (int(p[0], 16), int(p[1], 16)) for p in (line.split() for line in listing.splitlines())
            if len(p) == 4 and p[2] in "tTW"}


def _code_section(obj: Path) -> str:
    """The object's code section: ``.ltext`` where numba compiles for the large code model."""
    headers = subprocess.run(["objdump", "-h", str(obj)], capture_output=True, text=True, check=True).stdout
    return ".ltext" if " .ltext " in headers else ".text"


def _lines(obj: Path, counts) -> collections.Counter:
    """The samples ``counts`` (by offset in the code section) summed per ``file:line``."""
    section = _code_section(obj)
    offsets = sorted(counts)
    lines = collections.Counter()
    for chunk in range(0, len(offsets), 2000):
        part = offsets[chunk:chunk + 2000]
        found = subprocess.run(["addr2line", "-e", str(obj), "-j", section, *map(hex, part)], capture_output=True,
                               text=True, check=True).stdout.splitlines()
        for off, loc in zip(part, found):
            lines[loc] += counts[off]
    return lines


def _stages(source: Path) -> list[tuple[int, str]]:
    """(first line, name) of each stage of ``source``: a full-line comment starts one."""
    out = [(1, "(module)")]
    for n, line in enumerate(source.read_text().splitlines(), 1):
        text = line.strip()
        if text.startswith("#") and len(text) > 2:
            out.append((n, text.lstrip("#- ").split(",")[0][:60]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kernel", choices=sorted(KERNELS), default="lanes")
    ap.add_argument("--seconds", type=float, default=15.0, help="time sampled, after the compile")
    ap.add_argument("--episodes", type=int, default=None, help="episodes per run of the kernel")
    ap.add_argument("--top", type=int, default=25, help="lines listed")
    args = ap.parse_args(argv)
    for tool in ("perf", "nm", "objdump", "addr2line"):
        if shutil.which(tool) is None:
            raise SystemExit(f"profile_kernel: {tool} not found on PATH; it is needed to sample or map the kernel")
    module, name, batch = KERNELS[args.kernel]
    batch = args.episodes or batch
    with tempfile.TemporaryDirectory() as work:
        w = Path(work)
        child = CHILD.format(bench=str(ROOT / "benchmarks"), module=module, name=name, out=work, batch=batch,
                             seconds=args.seconds, lanes=args.kernel == "lanes")
        env = {**os.environ, "NUMBA_DEBUGINFO": "1", "NUMBA_CACHE_DIR": str(w / "cache")}
        print(f"compiling {name} with line tables (a fresh cache: 15-40 s), then sampling {args.seconds:g} s",
              flush=True)
        subprocess.run(["perf", "record", "-q", "-e", "cpu-clock", "-F", "2000", "-o", str(w / "perf.data"), "--",
                        sys.executable, "-c", child], env=env, check=True)
        address, symbol = (w / "kernel.txt").read_text().split()
        obj = w / "kernel.o"
        syms = _symbols(obj)
        base = int(address) - syms[symbol][0]                   # where the code section was loaded
        end = max(offset + size for offset, size in syms.values())
        ips = subprocess.run(["perf", "script", "-i", str(w / "perf.data"), "-F", "ip"], capture_output=True,
                             text=True, check=True).stdout.split()
        total = len(ips)
        offsets = (int(ip, 16) - base for ip in ips)
        counts = collections.Counter(off for off in offsets if 0 <= off < end)
        if not counts:
            raise SystemExit("profile_kernel: no sample fell inside the kernel")
        lines = _lines(obj, counts)
    inside = sum(counts.values())
    source = ROOT / "src" / (module.replace(".", "/") + ".py")
    stages = _stages(source)
    per_stage = collections.Counter()
    for loc, c in lines.items():
        path, _, line = loc.rpartition(":")
        if Path(path).name == source.name and line.isdigit():
            n = int(line)
            start, label = max((s for s in stages if s[0] <= n), key=lambda s: s[0])
            per_stage[f"{label} (line {start})"] += c
        else:
            per_stage[f"{Path(path).name or '?'} (other file or no line)"] += c
    print(f"{inside} of {total} samples in {name} ({100 * inside / total:.0f}%; the rest: Python, the compile)")
    print("\nby stage (a full-line comment of the source starts one):")
    for label, c in per_stage.most_common():
        print(f"  {100 * c / inside:5.1f}%  {label}")
    text = source.read_text().splitlines()
    print(f"\nthe {args.top} hottest lines:")
    for loc, c in lines.most_common(args.top):
        path, _, line = loc.rpartition(":")
        code = text[int(line) - 1].strip()[:80] if Path(path).name == source.name and line.isdigit() else ""
        print(f"  {100 * c / inside:5.1f}%  {Path(path).name}:{line}  {code}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
