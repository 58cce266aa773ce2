"""One frame of a run, drawn the way the figures draw it: agents (the leader green), links
of A (up solid blue, down dashed red), obstacles (X) with their protection radius, headings
where the dynamics has them; :func:`frame_rgb` gives it as an ``(H, W, 3)`` ``uint8`` image
(what a learning environment's ``render()`` returns)."""

from __future__ import annotations

import numpy as np

__all__ = ["draw_frame", "frame_rgb"]


def draw_frame(ax, positions: np.ndarray, pairs: np.ndarray, link_up: np.ndarray, obstacles: np.ndarray, *,
               leader: int, protection_radius: float | None = None, headings: np.ndarray | None = None,
               trails: np.ndarray | None = None) -> None:
    """Draw one episode's state on ``ax``: ``positions`` (N, 2), ``pairs`` (L, 2) the links of
    A, ``link_up`` (L,), ``obstacles`` (M, 2), ``headings`` (N,) or ``None``, ``trails``
    (T, N, 2) past positions or ``None``."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    n = positions.shape[0]
    if trails is not None and len(trails) > 1:
        ax.add_collection(LineCollection(trails.transpose(1, 0, 2), lw=0.6, color="0.75"))
    if len(pairs):
        segments = positions[pairs]
        ax.add_collection(LineCollection(segments[link_up], color="tab:blue", lw=1.2))
        ax.add_collection(LineCollection(segments[~link_up], color="tab:red", lw=1.2, ls="--"))
    colors = np.where(np.arange(n) == leader, "tab:green", "tab:blue")
    ax.scatter(positions[:, 0], positions[:, 1], c=colors, s=30, zorder=3)
    if headings is not None:
        ax.quiver(positions[:, 0], positions[:, 1], np.cos(headings), np.sin(headings), angles="xy", pivot="tail",
                  color="0.15", zorder=4, width=0.004)
    if len(obstacles):
        ax.scatter(obstacles[:, 0], obstacles[:, 1], marker="X", color="tab:orange", s=70, zorder=4)
        if protection_radius:
            for o in obstacles:
                ax.add_patch(plt.Circle(o, protection_radius, fill=False, ls=":", color="tab:orange"))
    ax.set_aspect("equal")


def frame_rgb(positions, pairs, link_up, obstacles, *, leader: int, protection_radius=None, headings=None,
              trails=None, limits=None, title: str = "", size=(480, 480)) -> np.ndarray:
    """The frame as an ``(H, W, 3)`` ``uint8`` array (``size`` = (W, H) pixels); ``limits``
    ``((x0, x1), (y0, y1))`` fixes the view (default: the points with a 1 m margin)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    dpi = 100
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    draw_frame(ax, positions, pairs, link_up, obstacles, leader=leader, protection_radius=protection_radius,
               headings=headings, trails=trails)
    if limits is None:
        pts = np.concatenate([positions, obstacles]) if len(obstacles) else positions
        lo, hi = pts.min(0) - 1.0, pts.max(0) + 1.0
        limits = ((lo[0], hi[0]), (lo[1], hi[1]))
    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    if title:
        ax.set_title(title, fontsize="small")
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    return image
