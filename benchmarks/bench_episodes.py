"""Batched episodes of paper-linear: ms per step, steps/s, agent-steps/s and peak memory against B.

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

from reformation.episodes import Randomization, simulate_episodes  # noqa: E402
from reformation.scenario import load_scenario  # noqa: E402


def run(batches=(1, 100, 1000, 10000), steps=200, loop_max=100) -> str:
    full = load_scenario("paper-linear").simulation.steps
    s = load_scenario("paper-linear", {"simulation.duration": steps * 0.05})
    rand = Randomization(position_std=0.2, obstacle_position_std=0.2, obstacle_velocity_std=0.01)
    rows = []
    for B in batches:
        t0 = time.perf_counter()
        simulate_episodes(s, B, randomization=rand)
        t = time.perf_counter() - t0
        mem = peak_memory_mb(lambda: simulate_episodes(s, min(B, 1000), randomization=rand))
        if B <= loop_max:
            t0 = time.perf_counter()
            for b in range(B):
                simulate_episodes(s, [b], randomization=rand)
            loop = f"{(time.perf_counter() - t0) / steps * 1e3:.2f}"
        else:
            loop = "-"
        per_step = t / steps
        rows.append([B, f"{per_step * 1e3:.2f}", loop, f"{1 / per_step:.1f}", f"{B * 5 / per_step:.3g}",
                     f"{per_step * full:.1f}", f"{mem:.0f}" + ("" if B <= 1000 else " (B=1000)")])
    return table(["B", "batched ms/step", "B separate runs ms/step", "steps/s", "agent-steps/s",
                  f"full run ({full} steps) est. [s]", "peak MB"], rows) + "\n"


if __name__ == "__main__":
    print(run())
