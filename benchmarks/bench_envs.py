"""Learning-environment throughput: the vector env (B episodes in one engine call) beside
Gymnasium's SyncVectorEnv of the single-episode env (one engine call per episode), in the
same run, on paper-linear with random actions (correction mode, autoreset on).

    python benchmarks/bench_envs.py            # prints the table
    python benchmarks/bench_envs.py --write    # and puts it into docs/envs.md
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import bench_main, machine  # noqa: E402

DOC = Path(__file__).resolve().parents[1] / "docs" / "envs.md"
BEGIN, END = "<!-- bench_envs: begin -->", "<!-- bench_envs: end -->"


def _rate(env, steps: int, n_agents: int, batch: int) -> float:
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    a = rng.uniform(-0.2, 0.2, (steps, batch, n_agents, 2)).astype(np.float32)
    env.step(a[0])                                              # warm-up
    t = time.perf_counter()
    for k in range(1, steps):
        env.step(a[k])
    return (steps - 1) * batch * n_agents / (time.perf_counter() - t)


def run() -> str:
    import gymnasium as gym
    from gymnasium.vector import SyncVectorEnv

    import reformation.envs  # noqa: F401  (registers the id)
    from reformation.envs import ENV_ID

    rows = []
    for B, steps in ((1, 400), (100, 200), (1000, 60)):
        v = gym.make_vec(ENV_ID, num_envs=B, vectorization_mode="vector_entry_point", scenario="paper-linear")
        rows.append((f"vector env, B = {B:,}", B, _rate(v, steps, 5, B)))
    for B, steps in ((16, 100),):
        s = SyncVectorEnv([lambda: gym.make(ENV_ID, scenario="paper-linear") for _ in range(B)])
        rows.append((f"Gymnasium SyncVectorEnv of the single env, B = {B}", B, _rate(s, steps, 5, B)))
    base = rows[-1][2]
    lines = [f"Measured {time.strftime('%Y-%m-%d')} on {machine()}, one core, by `python benchmarks/bench_envs.py`: "
             "paper-linear (5 agents, one obstacle, eq. (3) sensing), random correction actions, observations and "
             "rewards computed every step.\n",
             "| environment | agent-steps/s | vs SyncVectorEnv |", "|---|---:|---:|"]
    lines += [f"| {name} | {rate:,.0f} | {rate / base:.1f}x |" for name, _, rate in rows]
    return "\n".join(lines) + "\n"


def main() -> None:
    bench_main(run, DOC, BEGIN, END, __doc__.splitlines()[0])


if __name__ == "__main__":
    main()
