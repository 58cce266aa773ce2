"""Batched episodes of paper-linear on the NumPy engine: ms per step, steps/s, agent-steps/s and peak memory against B.

Each row runs `steps` steps of `simulate_episodes` with record=False (online metrics only),
beside the same number of steps of B = 1 run B times (the unbatched loop a user would write),
measured in the same process. The full-length estimate multiplies by the scenario's 3000 steps.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import peak_memory_mb, table  # noqa: E402

from reformation.studies.episodes import Randomization, simulate_episodes  # noqa: E402
from reformation.config.scenario import load_scenario  # noqa: E402


def _timed(s, B, rand):
    t0 = time.perf_counter()
    simulate_episodes(s, B, randomization=rand)
    return time.perf_counter() - t0


def run(batches=(1, 100, 1000, 10000), steps=200, loop_max=100, full_batch=10000) -> str:
    """Per-step cost from the difference of a ``steps`` and a ``2 * steps`` run (so set-up and
    the per-episode summary do not count), the fixed cost apart, and one full-length run."""
    numpy = {"simulation.backend": "numpy"}            # the NumPy engine (bench_compiled.py: the compiled one)
    base = load_scenario("paper-linear", numpy)
    full = base.simulation.steps
    short = load_scenario("paper-linear", {**numpy, "simulation.duration": steps * 0.05})
    long = load_scenario("paper-linear", {**numpy, "simulation.duration": 2 * steps * 0.05})
    rand = Randomization(position_std=0.2, obstacle_position_std=0.2, obstacle_velocity_std=0.01)
    rows = []
    for B in batches:
        t1, t2 = _timed(short, B, rand), _timed(long, B, rand)
        per_step = max(t2 - t1, 1e-9) / steps
        fixed = max(t1 - steps * per_step, 0.0)
        mem = peak_memory_mb(lambda: simulate_episodes(short, min(B, 1000), randomization=rand))
        if B <= loop_max:
            t0 = time.perf_counter()
            for b in range(B):
                simulate_episodes(short, [b], randomization=rand)
            loop = f"{(time.perf_counter() - t0) / steps * 1e3:.2f}"
        else:
            loop = "-"
        rows.append([B, f"{per_step * 1e3:.2f}", loop, f"{1 / per_step:.1f}", f"{B * 5 / per_step:.3g}",
                     f"{fixed:.2f}", f"{fixed + per_step * full:.1f}", f"{mem:.0f}" + ("" if B <= 1000 else " (B=1000)")])
    out = table(["B", "batched ms/step", "B separate runs ms/step", "steps/s", "agent-steps/s", "fixed cost [s]",
                 f"full run ({full} steps) est. [s]", "peak MB"], rows) + "\n"
    measured = _timed(base, full_batch, rand)
    return out + (f"\nMeasured: {full_batch} full-length randomised episodes ({full} steps) in "
                  f"{measured:.1f} s.\n")


if __name__ == "__main__":
    print(run())
