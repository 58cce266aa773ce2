"""Theorem 2 on large sparse graphs: merged-source flows (reformation.topology.flows) beside
a plain loop of scipy's maximum flow from the root to every agent, in the same run.

Graphs: a directed ring (so the root reaches everyone) plus 3 random in-arcs per agent
(about 4 arcs per agent); root 0, which has in-neighbours. Ours includes building the
certificate (k arc-disjoint walks per agent) and checking it; memory is the peak of
Python allocations (tracemalloc) during ours.

    python benchmarks/bench_topology.py [--write]   # --write: into docs/topology.md
"""

from __future__ import annotations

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


def ours(g, root: int):
    from reformation.topology.flows import rooted_connectivity, verify_certificate

    tracemalloc.start()
    t = time.perf_counter()
    r = rooted_connectivity(g, root)
    ok = verify_certificate(g, root, r)
    seconds = time.perf_counter() - t
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return r.k, ok, seconds, peak


def run(sizes=(1_000, 10_000, 100_000)) -> str:
    lines = [f"Measured {time.strftime('%Y-%m-%d')} on {machine()}, one core, by `python benchmarks/bench_topology.py`.\n",
             "| N | arcs | k | ours: flows + certificate checked [s] | ours: peak memory [MB] | scipy loop [s] | same k |",
             "|---:|---:|---:|---:|---:|---:|---|"]
    for n in sizes:
        g = graph(n)
        k, ok, sec, peak = ours(g, 0)
        assert ok
        if n <= SCIPY_MAX:
            k_ref, sec_ref = scipy_loop(g, 0)
            ref = f"{sec_ref:.2f}"
            same = "yes" if k_ref == k else "NO"
        else:
            ref, same = "not run", "-"
        lines.append(f"| {n:,} | {g.m:,} | {k} | {sec:.2f} | {peak / 2**20:.0f} | {ref} | {same} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    bench_main(run, DOC, BEGIN, END, __doc__.splitlines()[0])


if __name__ == "__main__":
    main()
