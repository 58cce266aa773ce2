"""Large swarms: ms per step against N and M, KD-tree paths beside the dense reference.

Workload: :func:`reformation.studies.swarm.lattice_swarm` (N agents on a lattice, about 3 links per
agent, M linear obstacles, the paper law, eq. (3) estimates sampled every 2 steps). Each row
times the same steps of one simulation through the tree paths (``neighbor_search = "tree"``)
and, where the N x M and N x N arrays fit, through the dense reference
(``neighbor_search = "dense"``), in the same process. "step" is :func:`reformation.sim.step`
(obstacles, links, sensing, consensus, law, Euler); "+ metrics" adds the online metrics of
that step (clearance, separation, contacts, formation error, link events). Set-up is not
counted. Peak memory is tracemalloc's peak over the timed steps (NumPy buffers included).

``python benchmarks/bench_swarm.py --engine`` times the swarm engine (:mod:`reformation.sim.swarm`,
compiled kernels, metrics fused) beside the NumPy tree path on the same scenario, each path in a
process of its own so that its peak resident memory (``ru_maxrss``: NumPy, numba and
everything else) is its own: N = 10,000 (M = 100), 100,000 (M = 1,000) and 1,000,000
(M = 10,000). Wall and CPU time (``time.process_time``; the kernels run on one thread) per
step, medians of 3 windows; the machine load (``uptime``) before and after. Set-up is not
timed (the graph checks accept the lattice by Gershgorin's bound, without the Lanczos solve).
"""

from __future__ import annotations

import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import fit_exponent, table  # noqa: E402

from reformation.core.formation import formation_error  # noqa: E402
from reformation.metrics import MetricsAccumulator  # noqa: E402
from reformation.config.scenario import with_overrides  # noqa: E402
from reformation.sim import build_model, initial_state, step  # noqa: E402
from reformation.studies.swarm import lattice_swarm  # noqa: E402

DENSE_MAX_PAIRS = 5_000_000        # the dense reference is run while N x M and N^2 / 2 stay below this


def _accumulator(model, B, N):
    s = model.scenario
    law_radius = model.law.protection_radius          # None: the law has none (as sim/rollout.py reads it)
    return MetricsAccumulator(
        batch=B, n_agents=N, arcs=model.arcs, adjacency=None, link_of_arc=model.link_of_arc,
        n_links=len(model.link_pairs), dt=model.dt, obstacle_radius=[o.collision_radius for o in s.obstacles],
        agent_radius=s.agents.collision_radius, protection_radius=s.sensing.detection_radius if law_radius is None else law_radius,
        settle_tolerance=s.metrics.settle_tolerance, restore_tolerance=s.metrics.restore_tolerance,
        search=s.simulation.neighbor_search)


def time_steps(scenario, *, steps=10, warmup=4, repeat=3, metrics=True, batch=1, cpu=None):
    """Median ms per step over ``repeat`` windows of ``steps`` steps, and the peak MiB
    (``batch`` copies of the scenario's start, perturbed by 0.1 m so they differ); ``cpu``, a
    list, gets the median CPU ms per step of the same windows appended."""
    model = build_model(scenario, batch)
    start = np.asarray(scenario.agents.positions, float)[None]
    state = initial_state(model, start + np.random.default_rng(1).normal(0, 0.1, (batch, *start.shape[1:])))
    B, N, _ = state.positions.shape
    acc = _accumulator(model, B, N) if metrics else None
    rng = np.random.default_rng(0)

    def advance(state):
        nxt, info = step(state, model, rng)
        if acc is not None:
            acc.update(info.t, state.positions, info.obstacle_pos, info.up, info.u_obs, info.velocity,
                       formation_error(state.positions, model.offsets, model.leader), infeasible=info.infeasible)
        return nxt

    for _ in range(warmup):
        state = advance(state)
    windows, cpu_windows = [], []
    tracemalloc.start()
    tracemalloc.reset_peak()
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            state = advance(state)
        windows.append((time.perf_counter() - t0) / steps)
        cpu_windows.append((time.process_time() - c0) / steps)
    if cpu is not None:
        cpu.append(float(np.median(cpu_windows)) * 1e3)
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return float(np.median(windows)) * 1e3, peak


def _row(n, m, steps, law="paper"):
    s = lattice_swarm(n, m, duration=100.0, law=law)
    tree = with_overrides(s, {"simulation.neighbor_search": "tree"})
    t_step, _ = time_steps(tree, steps=steps, metrics=False)
    t_all, peak = time_steps(tree, steps=steps, metrics=True)
    dense = "-"
    speedup = "-"
    if n * m <= DENSE_MAX_PAIRS and n * n // 2 <= DENSE_MAX_PAIRS:
        t_dense, _ = time_steps(with_overrides(s, {"simulation.neighbor_search": "dense"}), steps=steps, metrics=True)
        dense, speedup = f"{t_dense:.2f}", f"{t_dense / t_all:.1f}x"
    row = [n, m, f"{t_step:.2f}", f"{1e3 / t_step:.0f}", f"{n * 1e3 / t_step:.3g}", f"{t_all:.2f}", dense, speedup,
           f"{peak:.0f}"]
    return row, t_step, t_all


HEADER = ["N", "M", "step [ms]", "steps/s", "agent-steps/s", "step + metrics [ms]", "dense reference [ms]",
          "speed-up", "peak MiB"]


def run(ns=(1000, 3000, 10000, 30000, 100000), ms=(10, 100, 1000), steps=10,
        laws=("paper", "corrected", "apf", "orca", "cbf", "none"), batches=(1, 4, 16)) -> str:
    rows, t_steps, t_alls = [], [], []
    for n in ns:
        row, t_step, t_all = _row(n, max(1, n // 100), steps)
        rows.append(row)
        t_steps.append(t_step)
        t_alls.append(t_all)
    out = ["### Against N (M = N / 100)\n", table(HEADER, rows), ""]
    decade = [k for k, n in enumerate(ns) if n >= ns[-1] / 10]
    nd = [ns[k] for k in decade]
    out.append(f"Scaling exponent over N = {nd[0]:,} to {nd[-1]:,}: step {fit_exponent(nd, [t_steps[k] for k in decade]):.2f}, "
               f"step + metrics {fit_exponent(nd, [t_alls[k] for k in decade]):.2f} (1 = linear).\n")
    rows = [_row(10000, m, steps)[0] for m in ms]
    out += ["### Against M (N = 10,000)\n", table(HEADER, rows), ""]
    rows = []
    for B in batches:
        s = with_overrides(lattice_swarm(1000, 10, duration=100.0), {"simulation.neighbor_search": "tree"})
        t_all, peak = time_steps(s, steps=steps, batch=B)
        rows.append([B, 1000, 10, f"{t_all:.2f}", f"{1e3 / t_all:.0f}", f"{B * 1000 * 1e3 / t_all:.3g}", f"{peak:.0f}"])
    out += ["### Against B (N = 1,000, M = 10, tree paths)\n",
            "The KD-tree and neighbour-list queries run one episode at a time, so their cost grows with B; "
            "the rest of the step is batched.\n",
            table(["B", "N", "M", "step + metrics [ms]", "steps/s", "agent-steps/s", "peak MiB"], rows), ""]
    rows = [[law] + _row(10000, 100, steps, law)[0] for law in laws]
    out += ["### Per law (N = 10,000, M = 100)\n",
            "`paper`, `corrected`, `apf` and `none` work on the known pairs; `orca` solves every agent's LP "
            "against its 10 nearest agents (KD-tree) at every step, as RVO2 does; `cbf` acts only where an "
            "obstacle is known (a closed form for one, a QP for more).\n", table(["law"] + HEADER, rows), ""]
    return "\n".join(out)


def _one(n, m, path, steps, warmup=4, repeat=3):
    """One path of one row, in this process: ``{step, step_cpu, all, all_cpu, peak_mib}``."""
    import json
    import resource

    s = lattice_swarm(n, m, duration=100.0)
    out = {}
    if path == "tree":
        tree = with_overrides(s, {"simulation.neighbor_search": "tree", "simulation.backend": "numpy"})
        for metrics in (False, True):
            cpu = []
            key = "all" if metrics else "step"
            out[key], _ = time_steps(tree, steps=steps, warmup=warmup, repeat=repeat, metrics=metrics, cpu=cpu)
            out[key + "_cpu"] = cpu[0]
    else:
        import numba

        from reformation.sim.swarm import SwarmEpisode

        numba.set_num_threads(1)                          # as simulate runs it (docs/swarms.md)
        model = build_model(s, 1)
        start = np.asarray(s.agents.positions, float)
        p0 = start + np.random.default_rng(1).normal(0, 0.1, start.shape)   # as time_steps perturbs the start
        for metrics in (False, True):
            run = SwarmEpisode(model, p0, metrics=metrics)
            for _ in range(warmup):
                run.step()
            wall, cpu = [], []
            for _ in range(repeat):
                t0, c0 = time.perf_counter(), time.process_time()
                for _ in range(steps):
                    run.step()
                wall.append((time.perf_counter() - t0) / steps * 1e3)
                cpu.append((time.process_time() - c0) / steps * 1e3)
            key = "all" if metrics else "step"
            out[key], out[key + "_cpu"] = float(np.median(wall)), float(np.median(cpu))
    out["peak_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def run_engine(rows=((10_000, 100, 10), (100_000, 1_000, 10), (1_000_000, 10_000, 5))) -> str:
    """The swarm engine beside the NumPy tree path (see the module docstring)."""
    import json
    import subprocess

    def uptime():
        return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()

    before = uptime()
    table_rows = []
    for n, m, steps in rows:
        got = {}
        for path in ("tree", "swarm"):
            r = subprocess.run([sys.executable, __file__, "--one", str(n), str(m), path, str(steps)],
                               capture_output=True, text=True, check=True)
            got[path] = json.loads(r.stdout.strip().splitlines()[-1])
        t, w = got["tree"], got["swarm"]
        table_rows.append([n, m, f"{t['step']:.1f} ({t['step_cpu']:.1f})", f"{t['all']:.1f} ({t['all_cpu']:.1f})",
                           f"{w['step']:.1f} ({w['step_cpu']:.1f})", f"{w['all']:.1f} ({w['all_cpu']:.1f})",
                           f"{t['all'] / w['all']:.1f}x", f"{t['peak_mib']:.0f}", f"{w['peak_mib']:.0f}"])
    header = ["N", "M", "tree step [ms] (CPU)", "tree step + metrics [ms] (CPU)", "swarm step [ms] (CPU)",
              "swarm step + metrics [ms] (CPU)", "speed-up, wall (+ metrics)", "tree peak RSS [MiB]",
              "swarm peak RSS [MiB]"]
    return "\n".join([f"Load before: `{before}`", "", table(header, table_rows), "", f"Load after: `{uptime()}`"])


if __name__ == "__main__":
    if sys.argv[1:2] == ["--one"]:
        _one(int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], int(sys.argv[5]))
    elif sys.argv[1:2] == ["--engine"]:
        print(run_engine())
    else:
        print(run())
