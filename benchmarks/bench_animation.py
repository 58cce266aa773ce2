"""Animation speed: a 10,000-agent, 10 s swarm run into animation.mp4 (the issue's target:
under 60 s on one core), and the cost of a frame with blitting (ours: the background drawn
once, the moving collections drawn over it) beside a full redraw of the same figure each
frame (what matplotlib's FuncAnimation does without blit), in the same run.

    python benchmarks/bench_animation.py [--write]   # --write: into docs/outputs.md
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import bench_main, machine  # noqa: E402

DOC = Path(__file__).resolve().parents[1] / "docs" / "outputs.md"
BEGIN, END = "<!-- bench_animation: begin -->", "<!-- bench_animation: end -->"


def run(n_agents: int = 10_000, n_obstacles: int = 100, duration: float = 10.0) -> str:
    from reformation.outputs.animation import Animator, animate, frame_times
    from reformation.sim import simulate
    from reformation.studies.swarm import lattice_swarm

    s = lattice_swarm(n_agents, n_obstacles, duration=duration)
    t0 = time.perf_counter()
    result = simulate(s, record=True)
    t_sim = time.perf_counter() - t0
    traj = result.trajectory
    frames = len(frame_times(float(traj["t"][-1])))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        animate(traj, Path(tmp) / "animation.mp4", protection_radius=result.model.law.protection_radius, title=s.name)
        t_anim = time.perf_counter() - t0
        size = (Path(tmp) / "animation.mp4").stat().st_size
    a = Animator(traj, protection_radius=result.model.law.protection_radius)
    ks = np.linspace(0, len(traj["t"]) - 1, 20).astype(int)
    t0 = time.perf_counter()
    for k in ks:
        a.render(int(k))
    blit = (time.perf_counter() - t0) / len(ks)
    for art in a.moving:
        art.set_animated(False)
    t0 = time.perf_counter()
    for k in ks:
        a.draw(int(k))
        a.fig.canvas.draw()
        np.asarray(a.fig.canvas.buffer_rgba())
    full = (time.perf_counter() - t0) / len(ks)
    return (f"Measured {time.strftime('%Y-%m-%d')} on {machine()}, one core, by `python benchmarks/bench_animation.py`: "
            f"`lattice_swarm({n_agents:,}, {n_obstacles})`, {duration:g} s run ({len(traj['t'])} recorded steps, "
            f"simulated in {t_sim:.1f} s), 960 x 720 frames.\n\n"
            "| | value |\n|---|---:|\n"
            f"| animation.mp4, {frames} frames (a 10 s video at 30 fps) | **{t_anim:.1f} s**, {size / 2**20:.1f} MB |\n"
            f"| a frame, blitting (ours) | {1e3 * blit:.0f} ms |\n"
            f"| a frame, full redraw of the same figure (FuncAnimation without blit) | {1e3 * full:.0f} ms |\n")


def main() -> None:
    bench_main(run, DOC, BEGIN, END, __doc__.splitlines()[0])


if __name__ == "__main__":
    main()
