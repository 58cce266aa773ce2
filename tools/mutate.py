"""A small mutation-testing driver for reformation: AST operators, a copy of ``src/``, pytest.

Each mutant changes one node of one module's syntax tree:

* ``cmp``: a comparison operator flipped (``<`` <-> ``<=``, ``>`` <-> ``>=``, ``==`` <-> ``!=``,
  ``is`` <-> ``is not``, ``in`` <-> ``not in``);
* ``arith``: a binary operator swapped (``+`` <-> ``-``, ``*`` <-> ``/``, ``//`` -> ``*``,
  ``%`` -> ``*``, ``**`` -> ``*``, ``&`` <-> ``|``), in expressions and in augmented assignments;
* ``const``: a number constant changed (an integer ``c`` -> ``c + 1``, a float ``c`` ->
  ``c * 1.1``, or ``1.0`` if ``c == 0``); ``True`` <-> ``False``;
* ``negate``: the condition of an ``if``, ``while``, conditional expression or ``assert``
  negated;
* ``delete``: an augmented assignment ``x op= ...`` or a bare expression statement (a call)
  replaced by ``pass``;
* ``unary``: a unary minus or ``not`` removed; ``~`` removed.

Not mutated: docstrings and other strings, f-string parts, annotations, ``__all__``, and the
lines of a ``raise`` statement (input validation messages are checked elsewhere; a mutant there
changes which message is raised, not a computation).

The mutants are applied to a copy of ``src/`` under a temporary folder (the working tree is
never touched; ``--rev COMMIT`` takes ``src/`` from a commit instead of the working tree),
one at a time, and the module's test files, copied beside it when the run starts (with
``docs/``, ``examples/`` and ``pyproject.toml``), run against the copy through ``PYTHONPATH`` with ``pytest -x -q -p no:cacheprovider`` and ``HYPOTHESIS_PROFILE=mutation``.
A mutant is *killed* when the tests fail (or time out, or the mutant does not import), and
*survives* when they pass.

Usage::

    python tools/mutate.py --list                       # the mutants per module, nothing run
    python tools/mutate.py --out benchmarks/mutation    # run every module (sampled: --max)
    python tools/mutate.py --module core/links.py --only 12,40   # rerun some mutants

The result is ``OUT/results.json`` (every mutant with its outcome) and ``OUT/survivors.txt``.
The sample of a module with more than ``--max`` mutants is drawn with ``random.Random(seed)``
from the full list (``--seed``, default 0), so a run is reproducible and a rerun of the
survivors by id (``--only``) hits the same mutants.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
PY = sys.executable

#: Module (relative to src/reformation) -> the test files that judge it, quickest first (-x stops
#: at the first failure, so the quick ones kill most mutants in a second or two).
TESTS: dict[str, list[str]] = {
    "core/links.py": ["tests/test_links.py", "tests/metrics/test_definitions.py", "tests/test_sensing_pairs.py",
                      "tests/test_simulate.py"],
    "core/sensing.py": ["tests/test_sensing.py", "tests/test_sensing_pairs.py", "tests/test_avoidance.py",
                        "tests/test_faults.py", "tests/test_walls.py"],
    "core/formation.py": ["tests/test_formation.py", "tests/test_links.py", "tests/test_simulate.py",
                          "tests/sim/test_compiled.py"],
    "metrics/base.py": ["tests/metrics"],
    "metrics/accumulate.py": ["tests/metrics"],
    "metrics/admission.py": ["tests/metrics"],
    "metrics/communication.py": ["tests/metrics", "tests/test_faults.py"],
    "metrics/effort.py": ["tests/metrics"],
    "metrics/formation_error.py": ["tests/metrics"],
    "metrics/infeasible.py": ["tests/metrics"],
    "metrics/links.py": ["tests/metrics"],
    "metrics/proximity.py": ["tests/metrics"],
    "metrics/recovery.py": ["tests/metrics"],
    "topology/resilience.py": ["tests/topology/test_resilience.py", "tests/topology/test_formats.py",
                               "tests/test_reports.py"],
    "topology/report.py": ["tests/topology/test_formats.py", "tests/topology/test_resilience.py",
                           "tests/test_reports.py"],
    "sim/step.py": ["tests/test_simulate.py", "tests/test_faults.py", "tests/metrics/test_equivalence.py",
                    "tests/test_security.py", "tests/test_dynamics_runs.py::test_orca_in_the_loop_uses_the_state_velocity",
                    "tests/test_walls.py", "tests/sim/test_compiled.py"],
    # the numba kernels: each mutant is a fresh compile (seconds to a minute), so sample them (--max)
    "sim/_kernel.py": ["tests/sim/test_push_kernel.py", "tests/test_deadlock.py", "tests/sim/test_compiled.py",
                       "tests/sim/test_lanes.py", "tests/test_swarm_engine.py"],
    "sim/_lanes.py": ["tests/sim/test_lanes.py"],
    "sim/_swarm_kernel.py": ["tests/test_swarm_engine.py"],
    "avoidance/_orca_kernel.py": ["tests/test_orca_kernel.py"],
    "topology/_flow_kernel.py": ["tests/topology/test_flow_kernel.py"],
}

CMP_SWAP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
            ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is, ast.In: ast.NotIn, ast.NotIn: ast.In}
BIN_SWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.FloorDiv: ast.Mult,
            ast.Mod: ast.Mult, ast.Pow: ast.Mult, ast.BitAnd: ast.BitOr, ast.BitOr: ast.BitAnd}
SYMBOL = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!=", ast.Is: "is",
          ast.IsNot: "is not", ast.In: "in", ast.NotIn: "not in", ast.Add: "+", ast.Sub: "-", ast.Mult: "*",
          ast.Div: "/", ast.FloorDiv: "//", ast.Mod: "%", ast.Pow: "**", ast.BitAnd: "&", ast.BitOr: "|"}


@dataclass
class Mutant:
    module: str
    id: int
    line: int
    op: str
    what: str
    outcome: str = ""
    seconds: float = 0.0
    detail: str = ""


def _skipped_nodes(tree: ast.AST) -> set[int]:
    """ids of nodes never mutated: docstrings, annotations, __all__, f-strings, raise statements."""
    skip: set[int] = set()

    def mark(node):
        for sub in ast.walk(node):
            skip.add(id(sub))

    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                mark(body[0])
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for a in node.args.args + node.args.kwonlyargs + node.args.posonlyargs:
                if a.annotation is not None:
                    mark(a.annotation)
            if node.returns is not None:
                mark(node.returns)
        if isinstance(node, ast.AnnAssign):
            mark(node.annotation)
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            mark(node)
        if isinstance(node, (ast.JoinedStr, ast.Raise)):
            mark(node)
    return skip


def _candidates(tree: ast.AST):
    """Every (node, op, what) a mutant can be made of, in a fixed order (ast.walk's)."""
    skip = _skipped_nodes(tree)
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Compare):
            for k, op in enumerate(node.ops):
                if type(op) in CMP_SWAP:
                    out.append((node, ("cmp", k), f"{SYMBOL[type(op)]} -> {SYMBOL[CMP_SWAP[type(op)]]}"))
        elif isinstance(node, (ast.BinOp, ast.AugAssign)) and type(node.op) in BIN_SWAP:
            aug = "=" if isinstance(node, ast.AugAssign) else ""
            out.append((node, ("arith",), f"{SYMBOL[type(node.op)]}{aug} -> {SYMBOL[BIN_SWAP[type(node.op)]]}{aug}"))
        elif isinstance(node, ast.Constant) and type(node.value) in (int, float, bool):
            if isinstance(node.value, bool):
                out.append((node, ("const",), f"{node.value} -> {not node.value}"))
            elif isinstance(node.value, int):
                out.append((node, ("const",), f"{node.value} -> {node.value + 1}"))
            else:
                new = node.value * 1.1 if node.value != 0 else 1.0
                out.append((node, ("const",), f"{node.value!r} -> {new!r}"))
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.Not, ast.Invert)):
            if not (isinstance(node.op, ast.USub) and isinstance(node.operand, ast.Constant)):
                out.append((node, ("unary",), f"drop {type(node.op).__name__}"))
        if isinstance(node, (ast.If, ast.While, ast.IfExp, ast.Assert)) and id(node) not in skip:
            out.append((node, ("negate",), "negate condition"))
        if isinstance(node, ast.AugAssign) and id(node) not in skip:
            out.append((node, ("delete",), "delete statement"))
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Call) and id(node) not in skip:
            out.append((node, ("delete",), "delete call statement"))
    return out


class _Apply(ast.NodeTransformer):
    def __init__(self, target, op):
        self.target, self.op = target, op

    def visit(self, node):
        if node is not self.target:
            return self.generic_visit(node)
        kind = self.op[0]
        if kind == "cmp":
            node.ops[self.op[1]] = CMP_SWAP[type(node.ops[self.op[1]])]()
            return node
        if kind == "arith":
            node.op = BIN_SWAP[type(node.op)]()
            return node
        if kind == "const":
            v = node.value
            node.value = (not v) if isinstance(v, bool) else v + 1 if isinstance(v, int) else (v * 1.1 if v else 1.0)
            return node
        if kind == "unary":
            return node.operand
        if kind == "negate":
            node.test = ast.UnaryOp(op=ast.Not(), operand=node.test)
            return node
        if kind == "delete":
            return ast.Pass()
        raise AssertionError(kind)


def mutants_of(module: str, src: Path = SRC) -> tuple[str, list[Mutant]]:
    text = (src / "reformation" / module).read_text()
    tree = ast.parse(text)
    return text, [Mutant(module, k, getattr(n, "lineno", 0), op[0], what)
                  for k, (n, op, what) in enumerate(_candidates(tree))]


def mutated_source(text: str, index: int) -> str:
    tree = ast.parse(text)
    node, op, _ = _candidates(tree)[index]
    tree = _Apply(node, op).visit(tree)
    ast.fix_missing_locations(tree)
    return ast.unparse(tree)


def numba_dependents(src: Path, module: str) -> list[Path]:
    """The modules under ``src/reformation`` that compile with numba and import ``module``
    (relative to ``src/reformation``), directly or through one another. numba's disk cache
    checks a function against its own source file only (a hash of its text): a mutant of a
    compiled helper would not reach the cached machine code of the kernels that inline it
    unless their files change too (:func:`restamp`)."""
    root = src / "reformation"
    texts = {path: path.read_text() for path in sorted(root.rglob("*.py"))}

    def importers(rel: str) -> set[Path]:
        dotted = "reformation." + rel[:-3].replace("/", ".")
        package, _, name = dotted.rpartition(".")
        pattern = re.compile(rf"^\s*(from {re.escape(dotted)} import|import {re.escape(dotted)}\b|"
                             rf"from {re.escape(package)} import [^\n]*\b{re.escape(name)}\b)", re.MULTILINE)
        return {path for path, text in texts.items() if "njit" in text and pattern.search(text)}

    found: set[Path] = set()
    todo = [module]
    while todo:
        for path in importers(todo.pop()) - found - {root / module}:
            found.add(path)
            todo.append(path.relative_to(root).as_posix())
    return sorted(found)


_STAMP = re.compile(r"\n# mutate\.py restamp \d+\n\Z")


def restamp(paths: list[Path]) -> None:
    """A new last line in each of ``paths`` (a comment with a number never used before, in this
    run or another sharing the cache folder), so that numba recompiles what they define."""
    token = time.time_ns()
    for path in paths:
        text = _STAMP.sub("\n", path.read_text())
        path.write_text(text.rstrip("\n") + f"\n# mutate.py restamp {token}\n")


def _pytest(copy_src: Path, tests: list[str], timeout: float, cwd: Path = ROOT) -> tuple[str, float, str]:
    env = {**os.environ, "PYTHONPATH": str(copy_src), "HYPOTHESIS_PROFILE": "mutation",
           "PYTHONDONTWRITEBYTECODE": "1"}
    cmd = [PY, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "--no-header", "-o", "addopts=",
           "-W", "ignore", *tests]
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "killed", time.perf_counter() - t0, "timeout"
    dt = time.perf_counter() - t0
    tail = (p.stdout.strip().splitlines() or [""])[-1]
    if p.returncode == 0:
        return "survived", dt, tail
    if p.returncode in (1, 2, 3, 4):
        failed = [ln for ln in p.stdout.splitlines() if ln.startswith(("FAILED", "ERROR"))]
        return "killed", dt, (failed[0] if failed else tail)[:200]
    return "killed", dt, f"rc {p.returncode}: {tail}"[:200]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--module", action="append", help="module(s) relative to src/reformation (default: all)")
    ap.add_argument("--list", action="store_true", help="print the mutants and their count, run nothing")
    ap.add_argument("--max", type=int, default=0, help="mutants per module at most, a seeded sample (0: all)")
    ap.add_argument("--max-module", action="append", default=[], metavar="MODULE=N",
                    help="a different cap for one module, e.g. topology/resilience.py=150")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", help="comma-separated mutant ids (with one --module)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "mutation"), help="folder for the results")
    ap.add_argument("--timeout-factor", type=float, default=4.0)
    ap.add_argument("--rev", help="mutate src/ as of this git commit (git archive), not the working tree: "
                                  "mutant ids are then stable while others edit src/")
    ap.add_argument("--src", help="mutate this copy of src/ (a folder holding reformation/), e.g. one saved "
                                  "when the first run started, so that a rerun by id hits the same mutants")
    args = ap.parse_args(argv)
    keep_dir = tempfile.TemporaryDirectory(prefix="reformation-mutate-rev-")
    src = Path(args.src).resolve() if args.src else SRC
    if args.rev:
        archive = subprocess.run(["git", "archive", args.rev, "src"], cwd=ROOT, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", keep_dir.name], input=archive, check=True)
        src = Path(keep_dir.name) / "src"
    modules = args.module or list(TESTS)
    out = Path(args.out)
    plan: list[tuple[str, str, list[Mutant], list[str]]] = []
    for module in modules:
        text, muts = mutants_of(module, src)
        total = len(muts)
        if args.only:
            keep = {int(x) for x in args.only.split(",")}
            muts = [m for m in muts if m.id in keep]
        else:
            cap = dict(x.split("=") for x in args.max_module).get(module, args.max)
            if int(cap) and len(muts) > int(cap):
                muts = sorted(random.Random(f"{args.seed}:{module}").sample(muts, int(cap)), key=lambda m: m.id)
        tests = [t for t in TESTS[module] if (ROOT / t.split("::")[0]).exists()]   # fixed when the run starts
        plan.append((module, text, muts, tests))
        print(f"{module}: {total} mutants, {len(muts)} to run", flush=True)
        if args.list:
            for m in muts:
                print(f"  #{m.id:4d} line {m.line:4d} {m.op:7s} {m.what}")
    if args.list:
        return 0
    out.mkdir(parents=True, exist_ok=True)
    results: list[Mutant] = []
    os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(tempfile.gettempdir()) / "reformation-mutate-numba"))
    with tempfile.TemporaryDirectory(prefix="reformation-mutate-") as tmp:
        copy_src = Path(tmp) / "src"
        shutil.copytree(src, copy_src, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        # the tests as they are now, beside the copy: edits to tests/ during the run do not reach it
        for name in ("tests", "docs", "examples", "benchmarks"):     # some tests import benchmark scripts
            if (ROOT / name).is_dir():
                shutil.copytree(ROOT / name, Path(tmp) / name, ignore=shutil.ignore_patterns("__pycache__"))
        for name in ("pyproject.toml", "README.md", "CHANGELOG.md"):
            if (ROOT / name).exists():
                shutil.copy2(ROOT / name, Path(tmp) / name)
        for module, text, muts, tests in plan:
            target = copy_src / "reformation" / module
            dependents = numba_dependents(copy_src, module)     # restamped after every write of target
            # the unmutated module, as ast.unparse writes it, must pass: the baseline and its time
            target.write_text(ast.unparse(ast.parse(text)))
            restamp(dependents)
            outcome, base, detail = _pytest(copy_src, tests, timeout=1800, cwd=Path(tmp))
            if outcome != "survived":
                print(f"{module}: the unmutated copy fails its tests ({detail}); skipped", flush=True)
                target.write_text(text)
                restamp(dependents)
                continue
            print(f"{module}: baseline {base:.1f} s with {' '.join(tests)}", flush=True)
            for m in muts:
                target.write_text(mutated_source(text, m.id))
                restamp(dependents)
                m.outcome, m.seconds, m.detail = _pytest(copy_src, tests, timeout=max(30.0, args.timeout_factor * base),
                                                          cwd=Path(tmp))
                results.append(m)
                mark = "." if m.outcome == "killed" else "S"
                print(f"  {mark} #{m.id} line {m.line} {m.what} ({m.seconds:.1f} s)", flush=True)
            target.write_text(text)
            restamp(dependents)
    by_module: dict[str, dict] = {}
    for m in results:
        s = by_module.setdefault(m.module, {"run": 0, "killed": 0, "survived": []})
        s["run"] += 1
        if m.outcome == "killed":
            s["killed"] += 1
        else:
            s["survived"].append(m.id)
    name = "results.json" if not args.only else "rerun.json"
    source = {"rev": args.rev, "src": str(src) if args.src else None}
    (out / name).write_text(json.dumps({"source": source, "modules": by_module,
                                        "mutants": [asdict(m) for m in results]}, indent=1))
    lines = [f"{m.module} #{m.id} line {m.line} {m.op} {m.what}" for m in results if m.outcome == "survived"]
    (out / ("survivors.txt" if not args.only else "rerun_survivors.txt")).write_text("\n".join(lines) + "\n")
    for module, s in by_module.items():
        print(f"{module}: {s['killed']}/{s['run']} killed ({100 * s['killed'] / max(s['run'], 1):.1f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
