"""The benchmarks of docs/performance.md, measured for two revisions in the same run.

    python benchmarks/compare_commits.py --base 52ad64d [--head WORKTREE] [--repeat 3] [--quick]

The base revision is extracted with ``git archive REV | tar -x -C TMPDIR``; the head is the
working tree this script lives in unless ``--head`` names another directory (or a revision,
extracted the same way). Module paths may differ between the two (``reformation.episodes``
became ``reformation.studies.episodes``), so each side runs *its own* ``benchmarks/bench_*.py``
against *its own* ``src``: every measurement is one subprocess,
``PYTHONPATH=<tree>/src python -c DRIVER``, that imports that tree's bench module and calls
its internal timing functions (``bench_law.inputs`` + ``common.median_time``,
``bench_episodes._timed``, ``bench_swarm.time_steps``, ``bench_orca._window``), whose
signatures are the same in both trees (the driver checks that they exist).

Each job (one row of a bench's table, or a small group of them) runs base, head, base, head,
... ``--repeat`` times, so that a load on the machine falls on both sides alike; the table
gives the median of each number, the head/base ratio and a verdict: ``faster`` below 0.90,
``within 10%`` up to 1.10, ``SLOWER`` above. The subprocesses pin the BLAS pools to one
thread and use this interpreter (``--python`` to change it).

Sanity rows (same code on both sides: pyrvo's C++ step and the per-agent Python reference of
the paper law) must come out at ratio 1; where they move by more than 10% the machine was
too noisy to trust the rows measured next to them.

``--quick`` leaves out the full-length 10,000-episode run, N = 100,000 swarms, the swarm M-,
B- and per-law sweeps and the dense reference: about 4 minutes with ``--repeat 3`` on 2 cores,
against about 10 for the full set. ``--confirm K`` reruns each job that gave a SLOWER or NOISY
row K more pairs (the medians then cover all of them); ``--jobs`` runs the jobs of those numbers
only (as numbered on stderr); ``--json`` keeps every measurement. A job that fails on either
side is listed under the table and makes the exit status 1.

The per-law swarm rows work around the head's ``bench_swarm._accumulator``, which hands
``protection_radius=None`` to the metrics for laws without one (see ``_Model`` in the driver).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

# --- the driver, run in each subprocess -------------------------------------------------------

DRIVER = r'''
import json, statistics, sys, time
tree, job = sys.argv[1], json.loads(sys.argv[2])
sys.path.insert(0, tree + "/benchmarks")
import reformation
assert reformation.__file__.startswith(tree), (reformation.__file__, tree)
import numpy as np
from common import median_time

def need(mod, *names):
    missing = [n for n in names if not hasattr(mod, n)]
    if missing:
        raise SystemExit(f"{mod.__name__} in {tree} lacks {missing}")

out = {}
kind = job["kind"]
if kind == "law":
    import bench_law as b
    from reference_paper_law import paper_push
    need(b, "inputs", "make_law")
    law = b.make_law("paper")
    for n in job["ns"]:
        a, v, per = b.inputs(n, job["m"])
        law(a, v, per)
        t0 = time.perf_counter(); law(a, v, per); est = time.perf_counter() - t0
        number = max(1, int(0.02 / max(est, 1e-6)))
        out[f"vectorised law, N={n}, M={job['m']} [ms]"] = median_time(lambda: law(a, v, per), repeat=7, number=number) * 1e3
    n = job["reference_n"]
    if n:
        a, v, per = b.inputs(n, job["m"])
        lists = (a.tolist(), v.tolist(), per.position.tolist(), per.velocity.tolist(), per.known.tolist())
        out[f"sanity: per-agent Python reference, N={n} [ms]"] = median_time(lambda: paper_push(*lists), repeat=3) * 1e3
elif kind == "episodes":
    import bench_episodes as b
    need(b, "_timed", "load_scenario", "Randomization")
    steps, B = job["steps"], job["batch"]
    short = b.load_scenario("paper-linear", {"simulation.duration": steps * 0.05})
    long = b.load_scenario("paper-linear", {"simulation.duration": 2 * steps * 0.05})
    rand = b.Randomization(position_std=0.2, obstacle_position_std=0.2, obstacle_velocity_std=0.01)
    b._timed(short, min(B, 10), rand)                     # lazy imports and caches outside the timing
    per_step = []
    for _ in range(job["inner"]):
        t1, t2 = b._timed(short, B, rand), b._timed(long, B, rand)
        per_step.append(max(t2 - t1, 1e-9) / steps)
    out[f"batched ms/step, B={B} (steps={steps})"] = statistics.median(per_step) * 1e3
elif kind == "episodes_full":
    import bench_episodes as b
    need(b, "_timed", "load_scenario", "Randomization")
    base = b.load_scenario("paper-linear")
    rand = b.Randomization(position_std=0.2, obstacle_position_std=0.2, obstacle_velocity_std=0.01)
    B = job["batch"]
    out[f"{B} full-length episodes ({base.simulation.steps} steps) [s]"] = b._timed(base, B, rand)
elif kind == "swarm":
    import bench_swarm as b
    need(b, "time_steps", "lattice_swarm", "with_overrides")
    n, m, law, B, steps = job["n"], job["m"], job["law"], job["batch"], job["steps"]
    _accumulator = b._accumulator

    class _Model:
        """The model with ``law.protection_radius`` read as the engine reads it (sim/rollout.py):
        where a law has none (``None``, the head's AvoidanceLaw default), ``sensing.detection_radius``.
        bench_swarm._accumulator's ``getattr(law, "protection_radius", detection_radius)`` passes
        that None on, and ProximityMetric then fails on ``near <= None`` (apf, orca, cbf, none)."""

        def __init__(self, model):
            self._model = model
            self.law = type("LawView", (), {"protection_radius": model.scenario.sensing.detection_radius})()

        def __getattr__(self, key):
            return getattr(self._model, key)

    def _patched(model, B, N):
        if getattr(model.law, "protection_radius", 0.0) is None:
            return _accumulator(_Model(model), B, N)
        return _accumulator(model, B, N)

    b._accumulator = _patched
    s = b.lattice_swarm(n, m, duration=100.0, law=law)
    tree_s = b.with_overrides(s, {"simulation.neighbor_search": "tree"})
    tag = f"N={n}, M={m}" + (f", law={law}" if law != "paper" else "") + (f", B={B}" if B != 1 else "")
    if job["step"]:
        out[f"step, {tag} [ms]"] = b.time_steps(tree_s, steps=steps, metrics=False, batch=B)[0]
    out[f"step + metrics, {tag} [ms]"] = b.time_steps(tree_s, steps=steps, metrics=True, batch=B)[0]
    if job["dense"]:
        dense = b.with_overrides(s, {"simulation.neighbor_search": "dense"})
        out[f"dense reference, {tag} [ms]"] = b.time_steps(dense, steps=steps, metrics=True, batch=B)[0]
elif kind == "orca":
    import bench_orca as b
    need(b, "_window", "circle", "crowd", "Ours")
    import pyrvo  # noqa: F401
    b.Ours(*b.circle(100)).step()
    start = b.circle if job["window"] == "early" else b.crowd
    for n in job["ns"]:
        t, full, do, _, _ = b._window(start, n, job["warm"], job["steps"], True)
        w = job["window"]
        out[f"orca_step, {w}, N={n} [ms/step]"] = t * 1e3
        out[f"sanity: pyrvo do_step, {w}, N={n} [ms/step]"] = do * 1e3
        out[f"sanity: pyrvo from Python, {w}, N={n} [ms/step]"] = full * 1e3
else:
    raise SystemExit(f"unknown job {kind}")
print("RESULT " + json.dumps(out))
'''


def _job(kind: str, **params) -> dict:
    return {"kind": kind, **params}


def jobs(quick: bool) -> list[tuple[str, dict]]:
    """(benchmark, job) pairs, in the order they run."""
    out = [("bench_law", _job("law", ns=[100, 1000, 10000], m=10, reference_n=1000))]
    for B in (1, 100, 1000, 10000):
        out.append(("bench_episodes", _job("episodes", batch=B, steps=200, inner=3 if B <= 1000 else 2)))
    if not quick:
        out.append(("bench_episodes", _job("episodes_full", batch=10000)))
    ns = (1000, 3000, 10000, 30000) + (() if quick else (100000,))
    for n in ns:
        out.append(("bench_swarm", _job("swarm", n=n, m=max(1, n // 100), law="paper", batch=1, steps=10,
                                        step=True, dense=not quick and n <= 3000)))
    if not quick:
        for m in (10, 1000):
            out.append(("bench_swarm", _job("swarm", n=10000, m=m, law="paper", batch=1, steps=10,
                                            step=True, dense=False)))
        for B in (4, 16):
            out.append(("bench_swarm", _job("swarm", n=1000, m=10, law="paper", batch=B, steps=10,
                                            step=False, dense=False)))
        for law in ("corrected", "apf", "orca", "cbf", "none"):
            out.append(("bench_swarm", _job("swarm", n=10000, m=100, law=law, batch=1, steps=10,
                                            step=True, dense=False)))
    for window, warm in (("early", 0), ("crossing", 20)):
        out.append(("bench_orca", _job("orca", window=window, warm=warm, steps=20, ns=[1000, 3000, 10000])))
    return out


def _verdict_of(v: dict, quantity: str) -> str | None:
    pairs = min(len(v["base"]), len(v["head"]))
    if not pairs:
        return None
    return verdict(statistics.median(v["head"][:pairs]) / statistics.median(v["base"][:pairs]),
                   quantity.startswith("sanity:"))


# --- running ---------------------------------------------------------------------------------

def extract(rev: str, into: Path) -> Path:
    """``git archive REV | tar -x -C into``."""
    into.mkdir(parents=True, exist_ok=True)
    archive = subprocess.Popen(["git", "-C", str(ROOT), "archive", rev], stdout=subprocess.PIPE)
    subprocess.run(["tar", "-x", "-C", str(into)], stdin=archive.stdout, check=True)
    archive.stdout.close()
    if archive.wait() != 0:
        raise SystemExit(f"git archive {rev} failed")
    return into


def environment(tree: Path) -> dict:
    env = dict(os.environ)
    env.update(PYTHONPATH=str(tree / "src"), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
               MKL_NUM_THREADS="1", NUMEXPR_NUM_THREADS="1", VECLIB_MAXIMUM_THREADS="1",
               PYTHONHASHSEED="0")
    return env


def measure(python: str, tree: Path, job: dict, timeout: float) -> dict:
    proc = subprocess.run([python, "-c", DRIVER, str(tree), json.dumps(job)], cwd=tree, env=environment(tree),
                          capture_output=True, text=True, timeout=timeout, check=False)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"{job} failed in {tree} (rc {proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")
    return json.loads(lines[-1][len("RESULT "):])


class _Failed(Exception):
    def __init__(self, side: str, message: str):
        super().__init__(message)
        self.side, self.message = side, message


NOISY = "NOISY (sanity moved)"


def verdict(ratio: float, sanity: bool) -> str:
    if sanity:
        return "sanity ok" if abs(ratio - 1) <= 0.10 else NOISY
    if ratio < 0.90:
        return "faster"
    return "within 10%" if ratio <= 1.10 else "SLOWER"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--base", required=True, help="base revision (git archive)")
    p.add_argument("--head", default=str(ROOT), help="head: a directory (default: this working tree) or a revision")
    p.add_argument("--repeat", type=int, default=3, help="interleaved base/head pairs per job (median)")
    p.add_argument("--quick", action="store_true", help="leave out the long rows (see the module docstring)")
    p.add_argument("--only", nargs="*", default=None, help="benchmarks to run (bench_law bench_episodes ...)")
    p.add_argument("--jobs", nargs="*", type=int, default=None, metavar="K",
                   help="run only these jobs (1-based, as numbered in the progress lines on stderr)")
    p.add_argument("--python", default=sys.executable, help="interpreter of both sides")
    p.add_argument("--timeout", type=float, default=900, help="seconds per subprocess")
    p.add_argument("--confirm", type=int, default=0, metavar="K",
                   help="rerun each job with a SLOWER or NOISY row K more interleaved pairs (median over all)")
    p.add_argument("--json", type=Path, help="write every measurement here")
    args = p.parse_args(argv)

    tmp = Path(tempfile.mkdtemp(prefix="compare_commits_"))
    t_start = time.perf_counter()
    samples: dict[tuple[str, str], dict[str, list[float]]] = {}
    failures: list[tuple[str, dict, str, str]] = []
    confirmed: list[str] = []

    def run_job(k: int, bench: str, job: dict, pairs: int, what: str) -> set:
        """``pairs`` interleaved base/head measurements of ``job``; the quantities it gave."""
        t_job, got_keys = time.perf_counter(), set()
        try:
            for _ in range(pairs):
                for side, tree in (("base", base), ("head", head)):
                    try:
                        got = measure(args.python, tree, job, args.timeout)
                    except (RuntimeError, subprocess.TimeoutExpired) as e:
                        raise _Failed(side, str(e)) from None
                    for q, value in got.items():
                        samples.setdefault((bench, q), {"base": [], "head": []})[side].append(value)
                        got_keys.add((bench, q))
        except _Failed as e:
            failures.append((bench, job, e.side, e.message))
            print(e.message, file=sys.stderr)
        print(f"[{what} job {k}/{len(every)}] {bench} {job['kind']} "
              f"{ {key: v for key, v in job.items() if key != 'kind'} }: {time.perf_counter() - t_job:.0f} s",
              file=sys.stderr, flush=True)
        return got_keys

    try:
        base = extract(args.base, tmp / "base")
        head = Path(args.head).resolve() if Path(args.head).is_dir() else extract(args.head, tmp / "head")
        every = jobs(args.quick)
        todo = [(k, bench, job) for k, (bench, job) in enumerate(every, 1)
                if (args.only is None or bench in args.only) and (args.jobs is None or k in args.jobs)]
        keys = [run_job(k, bench, job, args.repeat, "run") for k, bench, job in todo]
        if args.confirm:
            for got, (k, bench, job) in zip(keys, todo):
                if any(_verdict_of(samples[key], key[1]) in ("SLOWER", NOISY) for key in got):
                    confirmed.append(f"job {k} ({bench} {job})")
                    run_job(k, bench, job, args.confirm, "confirm")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    wall = time.perf_counter() - t_start

    header = ["benchmark", "quantity", "base", "head", "head/base", "verdict", "head/base per repeat"]
    rows, counts = [], {}
    for (bench, q), v in samples.items():
        pairs = min(len(v["base"]), len(v["head"]))     # a job that failed part-way keeps its whole pairs
        if not pairs:
            continue                                    # reported below
        v = {"base": v["base"][:pairs], "head": v["head"][:pairs]}
        b, h = statistics.median(v["base"]), statistics.median(v["head"])
        ratio = h / b
        sanity = q.startswith("sanity:")
        verd = verdict(ratio, sanity)
        counts[verd] = counts.get(verd, 0) + 1
        per = ", ".join(f"{hh / bb:.2f}" for bb, hh in zip(v["base"], v["head"]))
        rows.append([bench, q, f"{b:.3g}", f"{h:.3g}", f"{ratio:.2f}", verd, per])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    cmd = "python benchmarks/compare_commits.py " + " ".join(argv if argv is not None else sys.argv[1:])
    sys.path.insert(0, str(HERE))
    from common import machine
    print(f"Base {args.base}, head {args.head}; {args.repeat} interleaved repeats, medians; "
          f"{date.today().isoformat()}, {machine()}; `{cmd}`; wall {wall:.0f} s.\n")
    if confirmed:
        print(f"Rerun {args.confirm} more pairs (--confirm) for: " + "; ".join(confirmed) + ".\n")
    print("\n".join(lines))
    if failures:
        print("\nFailed (no row):\n")
    for bench, job, side, message in failures:
        first = message.strip().splitlines()[-1] if message.strip() else "?"
        print(f"* {bench} {job}: FAILED on the {side} side: {first}")
    print("\n" + ", ".join(f"{n} {k}" for k, n in sorted(counts.items()))
          + (f", {len(failures)} failed" if failures else ""))
    if args.json:
        args.json.write_text(json.dumps({"base": args.base, "head": args.head, "repeat": args.repeat,
                                         "quick": args.quick, "confirm": args.confirm, "confirmed": confirmed, "wall_s": wall, "machine": machine(),
                                         "failures": [[bch, j, sd, msg] for bch, j, sd, msg in failures],
                                         "samples": [{"benchmark": bch, "quantity": q, **v}
                                                     for (bch, q), v in samples.items()]}, indent=1))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
