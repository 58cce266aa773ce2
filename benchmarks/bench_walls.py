"""Walls at scale: 10,000 agents among 1,000 wall segments against the same run without walls.

The swarm is :func:`reformation.studies.swarm.lattice_swarm` (10,000 agents on a 2 m lattice,
100 linear obstacles); the walls are 250 square blocks 0.6 m wide (1,000 segments), each in
the middle of a lattice cell, drawn from a seeded generator over the swarm's box. Each run
simulates ``--steps`` steps (metrics only, no trajectory); the time is the simulation's own,
the model built before the clock starts (``build_model``'s graph checks are the same with
and without walls). With walls every step adds the walls' perception (the pairs within the
detection radius, :class:`reformation.core.walls.SegmentGrid`), the law's use of them and the
wall metrics; the issue asks for at most twice the time without walls.

Run: ``python benchmarks/bench_walls.py [--steps 100] [--laws paper,apf] [--write]``
(``--write`` fills the block in docs/walls.md).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from common import machine, table, write_block

from reformation.sim.model import build_model, initial_state
from reformation.sim.rollout import MetricsObserver, rollout
from reformation.studies.swarm import lattice_swarm

N_AGENTS, N_BLOCKS = 10_000, 250


def blocks(n_agents: int, n_blocks: int, seed: int = 0) -> list[dict]:
    """``n_blocks`` squares 0.6 m wide in cells of the 2 m lattice (4 segments each)."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n_agents))) * 2.0
    centres = np.floor(rng.uniform(0, side, (n_blocks, 2)) / 2.0) * 2.0 + 1.0
    square = np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]])
    return [{"shape": "polygon", "points": (c + square).tolist()} for c in centres]


def timed(scenario, repeat: int) -> float:
    """Median seconds of a run of ``scenario`` (metrics only), the model built beforehand."""
    times = []
    for _ in range(repeat):
        model = build_model(scenario)
        state = initial_state(model)
        observer = MetricsObserver(model, 1)
        t0 = time.perf_counter()
        rollout(model, state, np.random.default_rng(scenario.simulation.seed), observers=(observer,))
        observer.finalize()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--laws", default="paper,apf")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--write", action="store_true", help="fill the block in docs/walls.md")
    args = ap.parse_args()
    walls = tuple(blocks(N_AGENTS, N_BLOCKS))
    rows = []
    for law in args.laws.split(","):
        base = lattice_swarm(N_AGENTS, 100, duration=args.steps * 0.05, law=law)
        without = timed(base, args.repeat)
        with_walls = timed(base.replace(walls=walls), args.repeat)
        rows.append([law, f"{1e3 * without / args.steps:.1f}", f"{1e3 * with_walls / args.steps:.1f}",
                     f"{with_walls / without:.2f}"])
        print(law, rows[-1], flush=True)
    text = (f"{N_AGENTS:,} agents, {4 * N_BLOCKS:,} wall segments ({N_BLOCKS} blocks), {args.steps} steps, "
            f"median of {args.repeat}; {machine()}.\n\n"
            + table(["law", "ms/step without walls", "ms/step with walls", "ratio"], rows) + "\n")
    print(text)
    if args.write:
        write_block(Path(__file__).resolve().parents[1] / "docs" / "walls.md", "<!-- bench_walls:begin -->",
                    "<!-- bench_walls:end -->", text)


if __name__ == "__main__":
    main()
