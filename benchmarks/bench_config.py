"""Configuration at scale: load, overrides, validation and model build of a large swarm.

Workload: :func:`reformation.studies.swarm.lattice_swarm` (N agents on a lattice, about 3 links
per agent, given as ``formation.arcs``, M = N / 100 linear obstacles). Stages, each timed on
its own (median of ``--repeat`` runs, after one warm-up run at the smallest N):

* ``lattice_swarm``: build the raw tables and :func:`~reformation.config.scenario.parse_scenario`
  them (the load);
* ``with_overrides``: one override, ``simulation.neighbor_search = "tree"``;
* ``validate``: :func:`~reformation.config.scenario.validate` of the overridden scenario, as
  :func:`~reformation.sim.model.build_model` calls it;
* ``build_model``: :func:`reformation.sim.model.build_model`, batch 1 (its own ``validate``
  call, the graph checks, the arrays of the model);
* ``total``: the four together;
* ``validate, new object``: ``validate`` of an equal scenario never validated
  (``dataclasses.replace(s)``): every field rule and cross-field check again (not in the total;
  a scenario that passed once is not checked again, so ``validate`` above can be ~0).

``--base SRC`` measures another checkout's ``src`` folder (e.g. ``git archive HEAD | tar -x -C
/tmp/base`` and ``--base /tmp/base/src``) in a subprocess and prints it beside this tree,
"before" and "after".

    python benchmarks/bench_config.py [--base /tmp/base/src] [--ns 1000 10000 100000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, table  # noqa: E402

STAGES = ("lattice_swarm", "with_overrides", "validate", "build_model")
EXTRA = ("validate, new object",)
NS = (1_000, 10_000, 100_000)


def time_stages(n: int, *, repeat: int = 3) -> dict:
    """Median seconds of each stage for ``lattice_swarm(n, n // 100)``."""
    import dataclasses

    from reformation.config.scenario import validate, with_overrides
    from reformation.sim.model import build_model
    from reformation.studies.swarm import lattice_swarm

    runs = {stage: [] for stage in STAGES + EXTRA}
    for _ in range(repeat):
        t0 = time.perf_counter()
        s = lattice_swarm(n, max(1, n // 100))
        t1 = time.perf_counter()
        s = with_overrides(s, {"simulation.neighbor_search": "tree"})
        t2 = time.perf_counter()
        validate(s)
        t3 = time.perf_counter()
        build_model(s)
        t4 = time.perf_counter()
        fresh = dataclasses.replace(s)
        t5 = time.perf_counter()
        validate(fresh)
        t6 = time.perf_counter()
        for stage, dt in zip(STAGES + EXTRA, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t6 - t5)):
            runs[stage].append(dt)
    out = {stage: sorted(v)[len(v) // 2] for stage, v in runs.items()}
    out["total"] = sum(out[stage] for stage in STAGES)
    return out


def measure(ns=NS, *, repeat: int = 3) -> dict:
    time_stages(min(ns), repeat=1)                 # warm-up: imports, first lookups
    return {n: time_stages(n, repeat=repeat) for n in ns}


def _measure_elsewhere(src: str, ns, repeat: int) -> dict:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}
    cmd = [sys.executable, __file__, "--json", "--repeat", str(repeat), "--ns", *map(str, ns)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True, cwd="/")
    return {int(k): v for k, v in json.loads(proc.stdout).items()}


def _ms(x: float) -> str:
    return f"{x * 1e3:,.0f}" if x >= 0.01 else f"{x * 1e3:.2f}"


def run(ns=NS, *, repeat: int = 3, base: str | None = None) -> str:
    """The markdown table: this tree, and beside it ``base`` (a ``src`` folder) if given."""
    after = measure(ns, repeat=repeat)
    before = _measure_elsewhere(base, ns, repeat) if base else None
    rows = []
    for n in ns:
        for stage in (*STAGES, "total", *EXTRA):
            row = [f"{n:,}", f"{max(1, n // 100):,}", stage]
            if before:
                b, a = before[n][stage], after[n][stage]
                row += [_ms(b), _ms(a), f"{b / a:,.0f}x" if a >= 1e-4 else "(done once)"]
            else:
                row.append(_ms(after[n][stage]))
            rows.append(row)
    header = ["N", "M", "stage"] + (["before [ms]", "after [ms]", "speed-up"] if before else ["time [ms]"])
    return table(header, rows) + "\n"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ns", type=int, nargs="+", default=list(NS))
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--base", help="src folder of another checkout, measured beside this one")
    p.add_argument("--json", action="store_true", help="print this tree's timings as JSON (seconds)")
    args = p.parse_args(argv)
    if args.json:
        print(json.dumps(measure(args.ns, repeat=args.repeat)))
        return
    print(f"Measured on {machine()}; median of {args.repeat} runs per stage.\n")
    print(run(args.ns, repeat=args.repeat, base=args.base))


if __name__ == "__main__":
    main()
