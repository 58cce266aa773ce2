"""ORCA in RVO2's circle scenario: reformation's vectorised step against pyrvo (RVO2 C++).

RVO2's ``examples/Circle.cpp`` settings: time step 0.25 s, neighbour distance 15 m, at most 10
neighbours, time horizon 10 s, radius 1.5 m, max speed 2 m/s; every agent heads for its
antipode, preferred velocity the vector to the goal, normalised where longer than 1 (so
1 m/s, as in the example). Both simulations start from the same positions with zero
velocity and step in the same process, one step of each in turn, so that a load on the
machine falls on both alike.

Three timings per step (median over the window):

* **reformation**: preferred velocities, :func:`reformation.avoidance.orca.orca_step`
  (KD-tree neighbours, lines from the current velocities, LP toward the preferred ones) and
  the position update, all NumPy, float64, one thread.
* **pyrvo from Python**: read every position back (``get_agent_position``), the preferred
  velocities (NumPy), ``set_agent_pref_velocity`` for every agent, ``do_step``.
* **pyrvo do_step**: the C++ step alone (float32; the PyPI wheel is built without OpenMP,
  so one thread too).

Two windows:

* **early**: the agents on one circle with Circle.cpp's arc spacing (250 agents on a 200 m
  circle: 5.03 m), so ``R = N * 5.03 m / 2 pi`` (1.6 km for 10,000 agents). Each agent sees
  its 4 nearest ring neighbours; the steps right after the start.
* **crossing**: the dense phase, where the circle has contracted onto its centre. A single
  circle of 10,000 agents takes 16,000 steps to get there, so the benchmark starts from it
  instead: the agents packed in a disc (hexagonal lattice, spacing 3.5 m for 3 m discs,
  jittered by 0.1 m, so no exact distance ties), each heading for its antipode through the
  centre, and both simulations warmed up by the same ``warm`` steps first. Every agent has
  its 10 neighbours, and the LPs bind.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import fit_exponent, machine, peak_memory_mb, table  # noqa: E402

from reformation.avoidance.orca import neighbors, orca_step  # noqa: E402

TIME_STEP = 0.25
PARAMS = dict(radius=1.5, max_speed=2.0, neighbor_distance=15.0, max_neighbors=10, time_horizon=10.0)
ARC_SPACING = 2 * np.pi * 200.0 / 250.0         # Circle.cpp: 250 agents on a circle of 200 m


def circle(n):
    """``n`` agents on a circle with Circle.cpp's spacing; goals at the antipodes."""
    radius = n * ARC_SPACING / (2 * np.pi)
    a = 2 * np.pi * np.arange(n) / n
    pos = radius * np.stack([np.cos(a), np.sin(a)], axis=1)
    return pos, -pos


def crowd(n, spacing=3.5, jitter=0.1, seed=0):
    """``n`` agents packed in a disc (hexagonal lattice, jittered); goals at the antipodes."""
    m = int(np.sqrt(n)) + 2
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1))
    lattice = np.stack([spacing * (i + 0.5 * j), spacing * np.sqrt(3) / 2 * j], axis=-1).reshape(-1, 2)
    pos = lattice[np.argsort(np.hypot(*lattice.T), kind="stable")[:n]]
    pos = pos + np.random.default_rng(seed).uniform(-jitter, jitter, pos.shape)
    return pos, -pos


def preferred(pos, goals):
    """RVO2's example: the vector to the goal, normalised where longer than 1."""
    d = goals - pos
    length = np.hypot(d[:, 0], d[:, 1])
    return np.where((length > 1)[:, None], d / np.where(length > 0, length, 1.0)[:, None], d)


class Ours:
    def __init__(self, pos, goals):
        self.pos, self.goals, self.vel = pos.copy(), goals, np.zeros_like(pos)

    def step(self):
        self.pos, self.vel, _ = orca_step(self.pos, self.vel, preferred(self.pos, self.goals), time_step=TIME_STEP,
                                          **PARAMS)


class RVO:
    def __init__(self, pos, goals):
        import pyrvo

        p = PARAMS
        self.sim = pyrvo.RVOSimulator(TIME_STEP, p["neighbor_distance"], p["max_neighbors"], p["time_horizon"],
                                      p["time_horizon"], p["radius"], p["max_speed"])
        for x in pos.tolist():
            self.sim.add_agent(tuple(x))
        self.goals, self.n = goals, len(pos)

    def positions(self):
        get = self.sim.get_agent_position
        return np.array([get(i).to_tuple() for i in range(self.n)])

    def step(self):
        """The whole step from Python; returns the seconds of ``do_step`` alone."""
        pref = preferred(self.positions(), self.goals)
        set_pref = self.sim.set_agent_pref_velocity
        for i, v in enumerate(pref.tolist()):
            set_pref(i, v)
        t0 = time.perf_counter()
        self.sim.do_step()
        return time.perf_counter() - t0


def _window(start, n, warm, steps, with_rvo):
    pos, goals = start(n)
    ours = Ours(pos, goals)
    rvo = RVO(pos, goals) if with_rvo else None
    t_ours, t_full, t_do = [], [], []
    for s in range(warm + steps):
        t0 = time.perf_counter()
        ours.step()
        t1 = time.perf_counter()
        do = rvo.step() if rvo else 0.0
        t2 = time.perf_counter()
        if s >= warm:
            t_ours.append(t1 - t0)
            t_full.append(t2 - t1)
            t_do.append(do)
    _, present = neighbors(ours.pos[None], neighbor_distance=PARAMS["neighbor_distance"],
                           max_neighbors=PARAMS["max_neighbors"])
    mem = peak_memory_mb(ours.step)
    med = statistics.median
    full, do = (med(t_full), med(t_do)) if rvo else (None, None)
    return med(t_ours), full, do, mem, present.sum(-1).mean()


def run(ns=(1000, 3000, 10000), steps=20, crossing_warm=20) -> str:
    try:
        import pyrvo  # noqa: F401
        with_rvo = True
    except ImportError:
        with_rvo = False
    Ours(*circle(100)).step()                   # imports (scipy.spatial) outside the timing
    out = [f"Machine: {machine()}.\n"]
    if not with_rvo:
        out.append("**pyrvo is not installed** (`pip install .[bench]`): only reformation's column is measured.\n")
    ms = lambda t: "-" if t is None else f"{t * 1e3:.2f}"  # noqa: E731
    for name, start, warm in (("early", circle, 0), ("crossing", crowd, crossing_warm)):
        rows, ts_ours, ts_do = [], [], []
        for n in ns:
            t, full, do, mem, nbrs = _window(start, n, warm, steps, with_rvo)
            ts_ours.append(t)
            ts_do.append(do)
            rows.append([n, f"{nbrs:.1f}", ms(t), ms(full), ms(do),
                         "-" if full is None else f"{full / t:.2f}x", "-" if do is None else f"{t / do:.2f}",
                         f"{1 / t:.0f}", f"{n / t:.3g}", f"{mem:.0f}"])
        first = f"steps {warm}-{warm + steps}" if warm else f"steps 0-{steps}"
        out.append(f"**{name}** ({first}, {'one circle' if start is circle else 'packed disc'}):\n")
        out.append(table(["N", "neighbours/agent", "reformation [ms/step]", "pyrvo from Python [ms/step]",
                          "pyrvo do_step [ms/step]", "speed-up vs pyrvo from Python",
                          "reformation / do_step", "steps/s", "agent-steps/s", "peak memory [MB]"], rows))
        exps = f"reformation {fit_exponent(ns, ts_ours):.2f}"
        if with_rvo:
            exps += f", pyrvo do_step {fit_exponent(ns, ts_do):.2f}"
        out.append(f"\nScaling exponent in N ({ns[0]:,} to {ns[-1]:,}): {exps}.\n")
    out.append("Peak memory: tracemalloc (NumPy buffers included) over one reformation step; pyrvo's C++ heap "
               "is not traced. `neighbours/agent`: present neighbours at the end of the window.\n")
    return "\n".join(out)


if __name__ == "__main__":
    print(run())
