"""ORCA in RVO2's circle scenario: reformation's step against pyrvo (RVO2 C++), side by side.

RVO2's ``examples/Circle.cpp`` settings: time step 0.25 s, neighbour distance 15 m, at most 10
neighbours, time horizon 10 s, radius 1.5 m, max speed 2 m/s; every agent heads for its
antipode, preferred velocity the vector to the goal, normalised where longer than 1 (so
1 m/s, as in the example). Both simulations start from the same positions with zero
velocity and step in the same process, one step of each in turn, so that a load on the
machine falls on both alike.

Timings per step (median over the window), each from the same state:

* **reformation**: preferred velocities, :func:`reformation.avoidance.orca.orca_step` and the
  position update, float64, with each engine: ``numpy`` (the vectorised reference: KD-tree
  neighbours, the LPs vectorised over agents, one thread) and ``numba`` (the compiled
  per-agent kernel, :mod:`reformation.avoidance._orca_kernel`: grid neighbours, agents in
  parallel) on one thread and on two (``numba.set_num_threads``). ``orca_step``'s default
  (``engine="auto"``) is the numba kernel where numba imports. The state advances by the
  numba result; the engines' velocities are compared at every step (``max |numba - numpy|``).
* **pyrvo from Python**: read every position back (``get_agent_position``), the preferred
  velocities (NumPy), ``set_agent_pref_velocity`` for every agent, ``do_step``.
* **pyrvo do_step**: the C++ step alone (float32; the PyPI wheel is built without OpenMP,
  so one thread).

CPU time (``time.process_time``, all threads of the process) is recorded beside the wall
time for the one-thread columns: on a loaded machine it says what the step costs, where the
wall time also says how much of a core the process got. ``OMP_WAIT_POLICY=PASSIVE`` (unless
set otherwise): numba's OpenMP threads sleep between steps rather than spin through pyrvo's.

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

``python benchmarks/bench_orca.py`` prints both tables (N = 1,000, 3,000, 10,000);
``python benchmarks/bench_orca.py --n 10000 --steps 40`` the N = 10,000 rows only.
"""

from __future__ import annotations

import os

# numba's OpenMP threads would otherwise spin after each parallel step and take CPU from the
# pyrvo step timed next to it (on two cores, half the machine): they sleep instead.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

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

    def step(self, engine="auto"):
        self.pos, self.vel, _ = orca_step(self.pos, self.vel, preferred(self.pos, self.goals), time_step=TIME_STEP,
                                          engine=engine, **PARAMS)

    def velocities(self, engine):
        """One step's new velocities from the current state (the state is not advanced)."""
        return orca_step(self.pos, self.vel, preferred(self.pos, self.goals), time_step=TIME_STEP, engine=engine,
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
        c0, t0 = time.process_time(), time.perf_counter()
        self.sim.do_step()
        t = time.perf_counter() - t0
        self.last_cpu = time.process_time() - c0          # CPU seconds of the same call
        return t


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


def _timed(fn):
    """``(result, wall seconds, CPU seconds)`` of ``fn()``."""
    c0, t0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def _side_by_side(start, n, warm, steps, with_rvo, threads=(1, 2)):
    """Per step, from the same state: the numpy engine, the numba kernel on each of
    ``threads``, pyrvo from Python and its ``do_step``. Returns medians (s) by column, the
    largest engine difference (m/s), present neighbours per agent, peak memory (MB)."""
    import numba

    pos, goals = start(n)
    ours = Ours(pos, goals)
    rvo = RVO(pos, goals) if with_rvo else None
    for _ in range(warm):
        ours.step("numpy")
        if rvo:
            rvo.step()
    cols = {"numpy": [], **{f"numba {t}": [] for t in threads}, "numba 1 cpu": [], "full": [], "do": [],
            "do cpu": []}
    diff = 0.0
    before = numba.get_num_threads()
    try:
        for _ in range(steps):
            ref, t, _ = _timed(lambda: ours.velocities("numpy"))
            cols["numpy"].append(t)
            for th in threads:
                numba.set_num_threads(th)
                got, t, c = _timed(lambda: ours.velocities("numba"))
                cols[f"numba {th}"].append(t)
                if th == 1:
                    cols["numba 1 cpu"].append(c)
                diff = max(diff, float(np.abs(got[1] - ref[1]).max()))
            ours.pos, ours.vel = got[0], got[1]
            if rvo:
                t1 = time.perf_counter()
                do = rvo.step()
                cols["full"].append(time.perf_counter() - t1)
                cols["do"].append(do)
                cols["do cpu"].append(rvo.last_cpu)
    finally:
        numba.set_num_threads(before)
    _, present = neighbors(ours.pos[None], neighbor_distance=PARAMS["neighbor_distance"],
                           max_neighbors=PARAMS["max_neighbors"])
    numba.set_num_threads(1)
    try:
        mem = peak_memory_mb(lambda: ours.velocities("numba"))
    finally:
        numba.set_num_threads(before)
    med = {k: (statistics.median(v) if v else None) for k, v in cols.items()}
    return med, diff, present.sum(-1).mean(), mem


def run_side_by_side(ns=(10000,), steps=20, crossing_warm=20) -> str:
    """The table of engines against pyrvo (the module docstring), one row per ``n``."""
    from reformation.avoidance.orca import kernel_engine

    try:
        import pyrvo  # noqa: F401
        with_rvo = True
    except ImportError:
        with_rvo = False
    why = kernel_engine()
    if why is not None:
        return f"The numba kernel is not available ({why}): `run()` times the NumPy engine only.\n"
    Ours(*circle(100)).step("numba")          # compile (or load the cache) and import outside the timing
    Ours(*circle(100)).step("numpy")
    out = [f"Machine: {machine()}. `orca_step`'s default engine here: numba.\n"]
    ms = lambda t: "-" if t is None else f"{t * 1e3:.2f}"  # noqa: E731
    ratio = lambda a, b: "-" if a is None or b is None else f"{a / b:.2f}x"  # noqa: E731
    for name, start, warm in (("early", circle, 0), ("crossing", crowd, crossing_warm)):
        rows = []
        for n in ns:
            m, diff, nbrs, mem = _side_by_side(start, n, warm, steps, with_rvo)
            rows.append([n, f"{nbrs:.1f}", ms(m["numpy"]), ms(m["numba 1"]), ms(m["numba 2"]), ms(m["full"]),
                         ms(m["do"]), ratio(m["do"], m["numba 1"]), ratio(m["do"], m["numba 2"]),
                         ratio(m["numpy"], m["numba 1"]), ms(m["numba 1 cpu"]), ms(m["do cpu"]),
                         ratio(m["do cpu"], m["numba 1 cpu"]), f"{diff:.1e}", f"{mem:.0f}"])
        first = f"steps {warm}-{warm + steps}" if warm else f"steps 0-{steps}"
        out.append(f"**{name}** ({first}, {'one circle' if start is circle else 'packed disc'}):\n")
        out.append(table(["N", "neighbours/agent", "numpy [ms/step]", "numba 1 thread [ms/step]",
                          "numba 2 threads [ms/step]", "pyrvo from Python [ms/step]", "pyrvo do_step [ms/step]",
                          "do_step / numba 1 thread", "do_step / numba 2 threads", "numpy / numba 1 thread",
                          "numba 1 thread CPU [ms/step]", "do_step CPU [ms/step]", "do_step / numba 1 thread, CPU",
                          "max abs(numba - numpy) [m/s]", "peak memory [MB]"],
                         rows))
        out.append("")
    out.append("Wall times are medians over the window, every column from the same state in the same step. "
               "CPU: `time.process_time` of the same calls. Peak memory: tracemalloc over one "
               "numba step (NumPy buffers; the kernel's scratch is not traced).\n")
    return "\n".join(out)


def run(ns=(1000, 3000, 10000), steps=20, crossing_warm=20) -> str:
    """The tables of ``docs/performance.md`` (:func:`run_side_by_side`; without numba, the
    NumPy engine against pyrvo: :func:`run_default_engine`)."""
    from reformation.avoidance.orca import kernel_engine

    if kernel_engine() is None:
        return run_side_by_side(ns, steps=steps, crossing_warm=crossing_warm)
    return run_default_engine(ns, steps=steps, crossing_warm=crossing_warm)


def run_default_engine(ns=(1000, 3000, 10000), steps=20, crossing_warm=20) -> str:
    """``orca_step``'s default engine against pyrvo, with the scaling exponents in N."""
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
    import argparse
    import subprocess

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="*", default=[1000, 3000, 10000], help="numbers of agents")
    parser.add_argument("--steps", type=int, default=20, help="steps timed per window")
    parser.add_argument("--repeat", type=int, default=1, help="runs of the whole table (load: uptime before each)")
    args = parser.parse_args()
    for r in range(args.repeat):
        load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
        print(f"Run {r + 1} of {args.repeat}; uptime before: {load}\n")
        print(run_side_by_side(tuple(args.n), steps=args.steps))
        load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
        print(f"uptime after: {load}\n")
