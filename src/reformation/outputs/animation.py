"""Animations of a recorded run: ``animation.mp4`` (H.264) or ``animation.gif``.

Every frame shows the agents (the leader green; headings where the dynamics has them),
the links of A (up: solid blue; down: dashed red; a recovered link turns blue again), the
obstacles (X) with their protection radius and their whole track (dotted), short trails of
the agents, a clock, and the live metrics of that instant: the clearance (nearest
agent-obstacle distance), the largest formation error and the links of A down.

**Timing.** The video lasts ``clamp(T, 10, 20)`` seconds for a run of ``T`` seconds (a 150 s
run: 20 s at 7.5x; a 5 s run: 10 s at 0.5x), at ``fps`` frames per second (30), unless
``speed`` is given (then ``T / speed`` seconds). Frame ``f`` shows the recorded instant
nearest to ``f * T / (frames - 1)``.

**Speed.** One figure; each frame updates the same artists (offsets and segments of
collections, no new artists), so a frame of a 10,000-agent swarm costs one draw of a few
collections (``benchmarks/bench_animation.py``).

MP4 goes through imageio with the ffmpeg binary of the ``imageio-ffmpeg`` wheel (``libx264``,
``yuv420p``, so that browsers and players open it); GIF through Pillow. The file is written
under a temporary name beside the target and renamed when complete.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from reformation.outputs.frames import draw_walls, walls_of

__all__ = ["Animator", "animate", "frame_times", "FORMATS", "DEFAULT_FPS"]

FORMATS = ("mp4", "gif")
DEFAULT_FPS = 30
#: Video length bounds, s, when no ``speed`` is given.
MIN_VIDEO, MAX_VIDEO = 10.0, 20.0
TRAIL_SECONDS = 5.0
#: Points of all trails together in one frame, at most.
TRAIL_POINTS = 20_000


def frame_times(duration: float, *, fps: int = DEFAULT_FPS, speed: float | None = None) -> np.ndarray:
    """The run times shown by the frames (module docstring).

    >>> len(frame_times(150.0)), len(frame_times(5.0)), len(frame_times(150.0, speed=10.0))
    (600, 300, 450)
    """
    from reformation.config.validation import InputError

    if isinstance(fps, bool) or not isinstance(fps, (int, np.integer)) or fps < 1:
        raise InputError(f"fps must be an integer >= 1; got {fps!r}")
    if speed is not None and (isinstance(speed, bool) or not isinstance(speed, (int, float)) or not np.isfinite(speed)
                              or speed <= 0):
        raise InputError(f"speed must be a finite number > 0 (run seconds per video second); got {speed!r}")
    video = min(max(duration, MIN_VIDEO), MAX_VIDEO) if speed is None else duration / speed
    frames = max(2, int(round(video * fps)))
    return np.linspace(0.0, duration, frames)


class Animator:
    """Draws the frames of one episode of a trajectory (a :class:`~reformation.sim.trajectory.Trajectory`
    or its mapping); :meth:`render` gives frame ``k`` (a recorded index) as an ``(H, W, 3)`` array."""

    def __init__(self, traj, *, episode: int = 0, protection_radius: float | None = None, title: str = "",
                 size=(960, 720), trail_seconds: float = TRAIL_SECONDS):
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import EllipseCollection
        from matplotlib.figure import Figure

        from reformation.core.links import links_down

        self.t = np.asarray(traj["t"], float)
        self.pos = np.asarray(traj["positions"], float)[:, episode]            # (T, N, 2)
        self.obs = np.asarray(traj["obstacles"], float)[:, episode]            # (T, M, 2)
        self.pairs = np.asarray(traj["link_pairs"], int)
        up = np.asarray(traj["up"], bool)[:, episode]
        self.link_up = ~links_down(up, np.asarray(traj["link_of_arc"], int), len(self.pairs))   # (T, L)
        self.error = np.asarray(traj["error"], float)[:, episode]
        self.headings = np.asarray(traj["headings"], float)[:, episode] if "headings" in traj else None
        self.leader = np.asarray(traj["leader_of"] if "leader_of" in traj else traj["leader"], int)   # (N,): several
        T, N, _ = self.pos.shape
        self.n = N
        dt = float(self.t[1] - self.t[0]) if T > 1 else 1.0
        self.trail = max(1, int(round(trail_seconds / dt)))
        # a trail is drawn through at most TRAIL_POINTS points in all (a swarm's trails are sparser
        # in time, not shorter): every `stride`-th recorded point
        self.stride = max(1, int(np.ceil(self.trail * N / TRAIL_POINTS)))
        if self.obs.shape[1]:
            from reformation.core.spatial import nearest_distance

            self.clearance = nearest_distance(self.pos, self.obs).min(axis=1)   # KD-tree for a swarm: no T x N x M array
        else:
            self.clearance = np.full(T, np.inf)
        self.walls = walls_of(traj)
        self.wall_clearance = None
        if self.walls:
            from reformation.core.walls import make_walls, nearest_wall

            geometry = make_walls([{"shape": "polygon" if s else "polyline", "points": p, "thickness": h}
                                   for p, s, h in self.walls])
            self.wall_clearance = nearest_wall(self.pos.reshape(-1, 2), geometry)[0].reshape(T, N).min(axis=1)
        pts = self.pos.reshape(-1, 2) if not self.obs.size else np.concatenate([self.pos.reshape(-1, 2),
                                                                               self.obs.reshape(-1, 2)])
        lo, hi = pts.min(0), pts.max(0)
        pad = 0.05 * float(np.max(hi - lo)) + (protection_radius or 0.5)
        dpi = 100
        self.fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi, layout="constrained")
        FigureCanvasAgg(self.fig)
        ax = self.ax = self.fig.add_subplot()
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(title or "run", fontsize="medium")
        if self.walls:
            draw_walls(ax, self.walls)                                           # static: in the background
        small = N <= 50
        lw = 1.2 if small else 0.4
        for m in range(self.obs.shape[1]):                                      # the whole tracks, once
            ax.plot(self.obs[:, m, 0], self.obs[:, m, 1], ls=":", lw=0.8, color="tab:orange")
        # one line each, pieces separated by NaN: a single path to draw (a collection would build a
        # path object per segment, which dominates a swarm's frame)
        self.trails, = ax.plot([], [], lw=0.6, color="0.7", zorder=1)
        self.up_lines, = ax.plot([], [], lw=lw, color="tab:blue", zorder=2, label="link up")
        self.down_lines, = ax.plot([], [], lw=lw, color="tab:red", ls="--", zorder=2, label="link down")
        colors = np.where(np.isin(np.arange(N), self.leader), "tab:green", "tab:blue")
        self.agents = ax.scatter(self.pos[0, :, 0], self.pos[0, :, 1], c=colors, s=36 if small else max(1.0, 3000 / N),
                                 zorder=3, label="agents (leader green)")
        self.quiver = None
        if self.headings is not None:
            span = float(np.max(hi - lo)) or 1.0
            self.arrow = 0.03 * span
            self.quiver = ax.quiver(self.pos[0, :, 0], self.pos[0, :, 1], np.cos(self.headings[0]) * self.arrow,
                                    np.sin(self.headings[0]) * self.arrow, angles="xy", scale_units="xy", scale=1,
                                    pivot="tip", color="0.15", zorder=4, width=0.004 if small else 0.0015)
        self.obstacles = ax.scatter(self.obs[0, :, 0] if self.obs.size else [], self.obs[0, :, 1] if self.obs.size else [],
                                    marker="X", color="tab:orange", s=80 if self.obs.shape[1] <= 20 else 20, zorder=4,
                                    label="obstacle")
        self.rings = None
        if protection_radius and self.obs.shape[1]:
            d = 2 * protection_radius
            self.rings = EllipseCollection(d, d, 0, units="xy", offsets=self.obs[0], offset_transform=ax.transData,
                                           facecolors="none", edgecolors="tab:orange", linestyles=":", zorder=4)
            ax.add_collection(self.rings)
        self.clock = ax.text(0.01, 0.99, "", transform=ax.transAxes, va="top", ha="left", fontsize="small",
                             family="monospace", bbox=dict(facecolor="white", alpha=0.8, edgecolor="0.8"))
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="x-small", borderaxespad=0.0)
        self.draw(len(self.t) - 1 if len(self.t) else 0)
        self.fig.canvas.draw()                      # lay the figure out once, with the widest clock text,
        self.fig.set_layout_engine("none")          # then keep it: a layout per frame costs more than the frame
        self.moving = [a for a in (self.trails, self.up_lines, self.down_lines, self.agents, self.quiver,
                                   self.obstacles, self.rings, self.clock) if a is not None]
        for a in self.moving:                       # the background without them, drawn once (blitting)
            a.set_animated(True)
        self.fig.canvas.draw()
        self.background = self.fig.canvas.copy_from_bbox(self.fig.bbox)

    def index(self, time: float) -> int:
        """The recorded index nearest to ``time`` (the earlier one on a tie)."""
        if not len(self.t):
            return 0
        j = int(np.searchsorted(self.t, time))
        if j > 0 and (j == len(self.t) or time - self.t[j - 1] <= self.t[j] - time):
            return j - 1
        return min(j, len(self.t) - 1)

    def draw(self, k: int) -> None:
        """Set the artists to recorded index ``k``."""
        p = self.pos[k]
        self.agents.set_offsets(p)
        seg = p[self.pairs] if len(self.pairs) else np.zeros((0, 2, 2))
        up = self.link_up[k]
        self.up_lines.set_data(*_pieces(seg[up]))
        self.down_lines.set_data(*_pieces(seg[~up]))
        start = max(0, k - self.trail)
        idx = np.arange(k, start - 1, -self.stride)[::-1]
        self.trails.set_data(*_pieces(self.pos[idx].transpose(1, 0, 2) if len(idx) > 1 else np.zeros((0, 2, 2))))
        if self.obs.shape[1]:
            self.obstacles.set_offsets(self.obs[k])
            if self.rings is not None:
                self.rings.set_offsets(self.obs[k])
        if self.quiver is not None:
            self.quiver.set_offsets(p)
            self.quiver.set_UVC(np.cos(self.headings[k]) * self.arrow, np.sin(self.headings[k]) * self.arrow)
        clear = self.clearance[k]
        walls = "" if self.wall_clearance is None else f"wall clearance {self.wall_clearance[k]:7.3f} m\n"
        self.clock.set_text(f"t = {self.t[k]:7.2f} s\nclearance {clear:7.3f} m\n{walls}"
                            f"max error {self.error[k].max():7.3f} m\nlinks down {int((~up).sum())} of {len(up)}")

    def render(self, k: int) -> np.ndarray:
        """Frame at recorded index ``k`` as an ``(H, W, 3)`` ``uint8`` array: the background
        drawn once, the moving artists drawn over it."""
        self.draw(k)
        canvas = self.fig.canvas
        canvas.restore_region(self.background)
        for a in self.moving:
            self.ax.draw_artist(a)
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def pixel(self, x: float, y: float) -> tuple[int, int]:
        """The (row, column) of the data point ``(x, y)`` in a rendered frame."""
        px, py = self.ax.transData.transform((x, y))
        h = int(self.fig.canvas.get_width_height()[1])
        return int(round(h - py)), int(round(px))


def _pieces(polylines: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(K, P, 2)`` polylines as the x and y of one line, the pieces separated by NaN."""
    K, P, _ = polylines.shape
    out = np.full((K, P + 1, 2), np.nan)
    out[:, :P] = polylines
    flat = out.reshape(-1, 2)
    return flat[:, 0], flat[:, 1]


def animate(traj, path, *, fmt: str | None = None, fps: int = DEFAULT_FPS, speed: float | None = None,
            protection_radius: float | None = None, title: str = "", episode: int = 0, size=(960, 720),
            progress: bool = False) -> Path:
    """Write the animation of ``traj`` to ``path`` (``.mp4`` or ``.gif``, or ``fmt``); returns the path."""
    import imageio.v2 as imageio

    from reformation.config.validation import InputError

    path = Path(path)
    fmt = fmt or path.suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        raise InputError(f"animation format must be one of {', '.join(FORMATS)}; got {fmt!r}")
    t = np.asarray(traj["t"], float)
    times = frame_times(float(t[-1]) if len(t) else 0.0, fps=fps, speed=speed)
    anim = Animator(traj, episode=episode, protection_radius=protection_radius, title=title, size=size)
    tmp = path.with_name(f".{path.stem}.partial-{os.getpid()}.{fmt}")
    if fmt == "mp4":
        writer = imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264", pixelformat="yuv420p",
                                    macro_block_size=16, ffmpeg_log_level="error", quality=7)
    else:
        writer = imageio.get_writer(tmp, format="GIF", mode="I", duration=1000.0 / fps, loop=0)
    frames = times
    if progress:
        from tqdm import tqdm

        frames = tqdm(times, desc="animate", unit="frame", leave=False)
    try:
        with writer:
            for when in frames:
                writer.append_data(anim.render(anim.index(when)))
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
