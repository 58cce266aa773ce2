"""Theorem 2 on large sparse graphs: merged-source flows (reformation.topology.flows), the
exact any-root search (compiled) and the whole sparse report, beside a plain loop of scipy's
maximum flow from the root to every agent, in the same run.

Graphs: a directed ring (so the root reaches everyone) plus 3 random in-arcs per agent
(about 4 arcs per agent); root 0, which has in-neighbours, so the any-root value is not the
fixed-root one and needs its own search. "Fixed-root" includes building the certificate (k
arc-disjoint walks per agent) and checking it; "any-root" is
``flows.any_root_search`` (exact, its witness pair checked by ``verify_any_root_pair``);
"report" is ``report.sparse_report``, everything the CLI prints (fixed-root, link and any-root
resilience, cuts, certificate, step bound). Times are single runs on one core, taken without
tracemalloc; the memory columns are the peak of Python and NumPy allocations (tracemalloc)
in a second run of the same computation (the compiled kernels' own scratch arrays, about 11
bytes per agent, are not traced). The numba kernels are loaded from their cache before the
clock starts.

    python benchmarks/bench_topology.py [--write]   # --write: into docs/topology.md
"""

from __future__ import annotations

import os
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import bench_main, machine  # noqa: E402

DOC = Path(__file__).resolve().parents[1] / "docs" / "topology.md"
BEGIN, END = "<!-- bench_topology: begin -->", "<!-- bench_topology: end -->"
SCIPY_MAX = 10_000


def graph(n: int, d: int = 3, seed: int = 0):
    from reformation.topology.flows import SparseDigraph

    rng = np.random.default_rng(seed)
    tail = np.concatenate([np.arange(n), rng.integers(0, n, n * d)])
    head = np.concatenate([(np.arange(n) + 1) % n, np.repeat(np.arange(n), d)])
    keep = tail != head
    pairs = np.unique(np.stack([tail[keep], head[keep]], 1), axis=0)
    return SparseDigraph.from_arcs(n, pairs[:, 0], pairs[:, 1])


def scipy_loop(g, root: int) -> tuple[int, float]:
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_flow

    t = time.perf_counter()
    m = csr_matrix((np.ones(g.m, np.int32), (g.tail, g.head)), shape=(g.n, g.n))
    k = min(maximum_flow(m, root, v).flow_value for v in range(g.n) if v != root)
    return int(k), time.perf_counter() - t


def timed(fn):
    """``(result, seconds, peak MB)``: one run timed, a second run under tracemalloc."""
    t = time.perf_counter()
    out = fn()
    seconds = time.perf_counter() - t
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return out, seconds, peak / 2**20


def fixed_root(g, root: int):
    from reformation.topology.flows import rooted_connectivity, verify_certificate

    r = rooted_connectivity(g, root)
    assert verify_certificate(g, root, r)
    return r.k


def any_root(g, root: int):
    from reformation.topology.flows import any_root_search, verify_any_root_pair

    s = any_root_search(g, root)
    assert verify_any_root_pair(g, s.x_side, s.y_side, s.high)
    return s


def report(g, root: int):
    from reformation.topology.report import sparse_report

    return sparse_report(g.n, np.stack([g.head, g.tail], 1), root + 1)


def warm() -> None:
    """Load (or compile) the numba kernels before any clock starts."""
    any_root(graph(50), 0)


def run(sizes=(1_000, 10_000, 100_000)) -> str:
    warm()
    load = os.getloadavg()
    lines = [f"Measured {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} on {machine()}, one core, by "
             f"`python benchmarks/bench_topology.py` (load average at the start {load[0]:.2f}, {load[1]:.2f}, "
             f"{load[2]:.2f}).\n",
             ("| N | arcs | k | fixed-root: flows + certificate checked [s] | [MB] | any-root c | any-root: exact, "
              "witness checked [s] | [MB] | rounds | visits | full report [s] | [MB] | scipy loop [s] | same k |"),
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for n in sizes:
        g = graph(n)
        k, sec, peak = timed(lambda g=g: fixed_root(g, 0))
        s, a_sec, a_peak = timed(lambda g=g: any_root(g, 0))
        r, r_sec, r_peak = timed(lambda g=g: report(g, 0))
        assert r["fixed_root_resilience"] == k - 1 and r["any_root_resilience"] == s.c - 1
        if n <= SCIPY_MAX:
            k_ref, sec_ref = scipy_loop(g, 0)
            ref = f"{sec_ref:.2f}"
            same = "yes" if k_ref == k else "NO"
        else:
            ref, same = "not run", "-"
        c = "bounds" if s.c is None else str(s.c)
        lines.append(f"| {n:,} | {g.m:,} | {k} | {sec:.2f} | {peak:.0f} | {c} | {a_sec:.2f} | {a_peak:.0f} | "
                     f"{s.rounds} | {s.visits:,} | {r_sec:.2f} | {r_peak:.0f} | {ref} | {same} |")
    load = os.getloadavg()
    lines.append(f"\nLoad average at the end: {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f}.")
    return "\n".join(lines) + "\n"


def main() -> None:
    bench_main(run, DOC, BEGIN, END, __doc__.splitlines()[0])


if __name__ == "__main__":
    main()
