"""The paper law: vectorised (reformation) against the per-agent Python reference, same inputs.

Prints ms per evaluation for N agents, M obstacles (B = 1, all pairs known), and the
scaling exponent of the vectorised law over a decade of N.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import fit_exponent, median_time, table  # noqa: E402
from reference_paper_law import paper_push  # noqa: E402

from reformation.avoidance import make_law  # noqa: E402
from reformation.core.sensing import Perception  # noqa: E402


def inputs(n, m, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-10, 10, (1, n, 2))
    v = rng.normal(0, 0.3, (1, n, 2))
    op = a[:, :, None] + rng.uniform(-1, 1, (1, n, m, 2))
    ov = rng.normal(0, 0.2, (1, n, m, 2))
    return a, v, Perception(op, ov, np.ones((1, n, m), bool))


def run(ns=(100, 1000, 10000), m=10, reference_max=10000) -> str:
    law = make_law("paper")
    rows, fast_t = [], []
    for n in ns:
        a, v, per = inputs(n, m)
        t_fast = median_time(lambda: law(a, v, per), repeat=5)
        fast_t.append(t_fast)
        if n <= reference_max:
            lists = (a.tolist(), v.tolist(), per.position.tolist(), per.velocity.tolist(), per.known.tolist())
            t_ref = median_time(lambda: paper_push(*lists), repeat=1)
            ref = f"{t_ref * 1e3:.1f}"
            speedup = f"{t_ref / t_fast:.0f}x"
        else:
            ref = speedup = "-"
        rows.append([n, m, f"{t_fast * 1e3:.2f}", ref, speedup, f"{n * m / t_fast:.3g}"])
    out = table(["N", "M", "vectorised [ms]", "per-agent Python [ms]", "speed-up", "pairs/s"], rows)
    return out + f"\n\nScaling exponent of the vectorised law in N (M = {m}): {fit_exponent(ns, fast_t):.2f}\n"


if __name__ == "__main__":
    print(run())
