"""The compiled engine beside the NumPy engine: batched paper-linear episodes, in one process.

Both engines run the same `simulate_episodes` call (per-episode randomisation, online metrics
only, full length: 3000 steps of 5 agents); only `simulation.backend` differs. The compiled
engine is measured on one thread and on every CPU this process may use. The JIT compile is
measured apart, in fresh processes: with an empty numba cache (compile and write the cache),
then with the cache written (what every later cold start costs).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import bench_main, machine, table  # noqa: E402

from reformation.config.scenario import load_scenario  # noqa: E402
from reformation.sim.model import build_model, initial_state  # noqa: E402
from reformation.sim.compiled import simulate_compiled  # noqa: E402
from reformation.studies.episodes import Randomization, episode_starts, simulate_episodes  # noqa: E402

DOC = Path(__file__).resolve().parent.parent / "docs" / "performance.md"
BEGIN, END = "<!-- bench_compiled:begin -->", "<!-- bench_compiled:end -->"
HEADING = "## The compiled engine: batched episodes as machine code"
#: The section's text in docs/performance.md above the measured block (run_all.py writes it too).
INTRO = """`simulation.backend = "auto" | "numpy" | "compiled"` (default `auto`) chooses the engine of
`simulate` and `simulate_episodes`, so of `reformation run --episodes`, `sweep`, `compare`
and the studies. The NumPy engine (`reformation.sim.step`, the stages in one rollout loop)
is the readable reference and runs everything; the compiled engine
(`reformation.sim._kernel`, compiled by numba, which the default install brings) runs
whole episodes of small formations one after another in compiled loops, split over threads
(`threads=`; default: the CPUs the process may use). Where a run draws no random number and
has ideal links, the single integrator and the sign laws or none (the paper's scenarios),
a batch of 64 episodes or more runs in groups of 64 side by side in SIMD lanes
(`reformation.sim._lanes`; the last group filled up with copies of episode 0, whose results
are dropped, so that such a batch compiles one kernel, not two), with the scalar kernel's
results to the bit (`tests/sim/test_lanes.py`). `auto` takes the compiled engine
where it applies; `result.engine` says which engine ran and `result.engine_note` why not the
compiled one where it did not (`reformation run --episodes` prints it and writes it into
`metrics.json`). `backend = "compiled"` on a run it does not cover is an error naming the
reason.

**What it covers:** the laws `paper`, `corrected`, `apf` and `none` (every parameter);
estimate and oracle sensing, with noise and missed samples; eq. (11) with hysteresis and
dwell under the whitelist; packet loss (Bernoulli, Gilbert-Elliott), delay, drop and hold;
agents that stop moving or transmitting; single-integrator and unicycle dynamics (speed and
turn-rate limits); obstacles on static, linear, circular and waypoint tracks; feed-forward;
every default metric. **Where it falls back to NumPy**, and says so: the laws `orca` and
`cbf`, the double integrator, open trust and intruders, a recorded trajectory (the compiled
engine keeps the metrics only, so `reformation run` without `--episodes` records on NumPy),
a custom metric set or extra observers, more than 64 agents or KD-tree neighbour search (the
swarm paths), and a batch that shares one random generator while it draws (the NumPy engine
interleaves such draws step by step; `simulate_episodes` gives each episode its own stream).

**Equivalence** (`tests/sim/test_compiled.py`): over randomized scenarios that combine every
covered feature, positions agree with the NumPy engine within 1e-12 m at every step, the
integer and boolean metrics are equal, event times equal to the step, and the real metrics
agree to 1e-12 relative; episode `b` draws the same numbers from its own stream in both
engines and in any batch. The remaining differences are in the order of a few floating-point
sums (NumPy's eq. (2) is a BLAS matrix product); where NumPy's order is known the kernel
follows it (its pairwise sum for the RMS error, the square root before every comparison with
a radius)."""
RAND = Randomization(position_std=0.2, obstacle_position_std=0.2, obstacle_velocity_std=0.01)
COLD = """
import sys, time; t0 = time.perf_counter()
from reformation.config.scenario import load_scenario
from reformation.studies.episodes import simulate_episodes
r = simulate_episodes(load_scenario("paper-linear", {"simulation.backend": "compiled"}), int(sys.argv[1]))
print(time.perf_counter() - t0)
"""


def _cpus() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def cold_start() -> tuple[tuple[float, float], tuple[float, float]]:
    """Seconds of a fresh process's first run: one episode (the scalar kernel), and 100
    episodes (the lane kernel alone: two groups, the second filled up), each with an empty
    numba cache of its own (compile and write the cache), then with that cache written."""
    runs = []
    for batch in (1, 100):
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            runs.append(tuple(float(subprocess.run([sys.executable, "-c", COLD, str(batch)], env=env,
                                                   capture_output=True, text=True, check=True).stdout.split()[-1])
                              for _ in range(2)))
    return runs[0], runs[1]


def run(batch: int = 10_000) -> str:
    compiled = load_scenario("paper-linear", {"simulation.backend": "compiled"})
    numpy = load_scenario("paper-linear", {"simulation.backend": "numpy"})
    steps, n = compiled.simulation.steps, compiled.agents.count
    (compile_s, cached_s), (compile_lanes, cached_lanes) = cold_start()
    # load both kernels in this process (compiling them here if the cache is stale), so that no
    # timed row includes a compile: 2 episodes run in the scalar kernel, 64 in the lanes
    simulate_episodes(compiled, 2, randomization=RAND)
    simulate_episodes(compiled, 64, randomization=RAND)
    rows = []
    agent_steps = batch * (steps + 1) * n
    t_numpy = _timed(lambda: simulate_episodes(numpy, batch, randomization=RAND))
    rows.append(["NumPy engine", 1, batch, f"{t_numpy:.2f}", f"{agent_steps / t_numpy:.3g}", "1.0x"])
    cpus = _cpus()
    _, positions, specs = episode_starts(compiled, range(batch), compiled.simulation.seed, RAND)
    model = build_model(compiled, batch, obstacle_specs=specs)        # the same episodes as simulate_episodes'
    state = initial_state(model, positions)
    for threads in sorted({1, cpus}):
        scalar = _timed(lambda: simulate_compiled(model, state, None, threads=threads, lanes=False))
        rows.append([f"compiled scalar kernel alone (lanes=False), {threads} thread{'s' if threads > 1 else ''}",
                     threads, batch, f"{scalar:.2f}", f"{agent_steps / scalar:.3g}", f"{t_numpy / scalar:.1f}x"])
    for threads in sorted({1, cpus}):
        whole = _timed(lambda: simulate_episodes(compiled, batch, randomization=RAND, threads=threads))
        kernel = _timed(lambda: simulate_compiled(model, state, None, threads=threads))
        rows.append([f"compiled, {threads} thread{'s' if threads > 1 else ''}", threads, batch, f"{whole:.2f}",
                     f"{agent_steps / whole:.3g}", f"{t_numpy / whole:.1f}x"])
        rows.append([f"compiled kernel alone, {threads} thread{'s' if threads > 1 else ''}", threads, batch,
                     f"{kernel:.2f}", f"{agent_steps / kernel:.3g}", f"{t_numpy / kernel:.1f}x"])
    hundred = min(_timed(lambda: simulate_episodes(compiled, 100, randomization=RAND)) for _ in range(5))
    text = table(["engine", "threads", "episodes", "seconds", "agent-steps/s", "vs NumPy"], rows)
    return (f"Measured {time.strftime('%Y-%m-%d')} on {machine()} by `python benchmarks/bench_compiled.py "
            f"--write`: paper-linear, {steps} steps of {n} agents, per-episode randomisation, online metrics only.\n\n"
            f"{text}\n\n"
            f"100 episodes, compiled, once loaded: {hundred:.3f} s (best of 5). Cold start of a fresh process "
            f"(import and the first run; each kind of run compiles one kernel): one episode (the scalar kernel) "
            f"{compile_s:.1f} s with an empty numba cache (the compile), {cached_s:.1f} s with the cache written; "
            f"100 episodes (the lane kernel) {compile_lanes:.1f} s with an empty cache, {cached_lanes:.1f} s "
            f"with it written. "
            f"\"Kernel alone\" is `simulate_compiled` on a model built from the same randomised episodes: the "
            f"rest of `simulate_episodes` is drawing them (one generator per episode), building the model and "
            f"the result table. The compiled rows "
            f"run groups of 64 episodes in the lane kernel, the last group (here 16 episodes) filled up with "
            f"copies of episode 0; \"lanes=False\" runs every episode in the scalar kernel.\n")


if __name__ == "__main__":
    bench_main(run, DOC, BEGIN, END, __doc__.splitlines()[0])
