"""One frame of a run, drawn the way the figures draw it: agents (the leader green), links
of A (up solid blue, down dashed red), obstacles (X) with their protection radius, headings
where the dynamics has them; :func:`frame_rgb` gives it as an ``(H, W, 3)`` ``uint8`` image
(what a learning environment's ``render()`` returns)."""

from __future__ import annotations

import numpy as np

__all__ = ["draw_frame", "frame_rgb", "walls_of", "draw_walls", "wall_outlines"]


def walls_of(traj) -> list[tuple[np.ndarray, bool, float]]:
    """The walls of a trajectory (a :class:`~reformation.sim.trajectory.Trajectory` or the
    mapping of a ``trajectory.npz``): ``(points (P, 2), solid, thickness)`` each; ``[]``: none."""
    if "wall_points" not in traj:
        return []
    points, first = np.asarray(traj["wall_points"], float), np.asarray(traj["wall_first"], int)
    ends = [*first[1:].tolist(), len(points)]
    return [(points[a:b], bool(s), float(h)) for a, b, s, h in
            zip(first.tolist(), ends, np.asarray(traj["wall_solid"]), np.asarray(traj["wall_thickness"]))]


def wall_outlines(walls) -> list[np.ndarray]:
    """Each wall's outline as a closed ring ``(P, 2)`` to fill (a polygon, or a thick wall's
    buffer), or its centreline to stroke (a line of zero thickness)."""
    out = []
    for points, solid, thickness in walls:
        if thickness > 0:
            import shapely

            geom = shapely.Polygon(points) if solid else shapely.LineString(points)
            shape = geom.buffer(thickness / 2, quad_segs=8)
            parts = getattr(shape, "geoms", [shape])
            out += [np.asarray(p.exterior.coords) for p in parts if not p.is_empty]
        elif solid:
            out.append(np.vstack([points, points[:1]]))
        else:
            out.append(np.asarray(points))
    return out


def draw_walls(ax, walls) -> None:
    """Walls on ``ax``: polygons and thick walls filled dark grey, zero-thickness lines stroked."""
    from matplotlib.patches import Polygon

    for (points, solid, thickness), ring in zip(walls, wall_outlines(walls)):
        if solid or thickness > 0:
            ax.add_patch(Polygon(ring, closed=True, facecolor="0.35", edgecolor="0.2", lw=0.8, zorder=2))
        else:
            ax.plot(ring[:, 0], ring[:, 1], color="0.2", lw=2.0, solid_capstyle="round", zorder=2)


def draw_frame(ax, positions: np.ndarray, pairs: np.ndarray, link_up: np.ndarray, obstacles: np.ndarray, *,
               leader: int, protection_radius: float | None = None, headings: np.ndarray | None = None,
               trails: np.ndarray | None = None, walls=()) -> None:
    """Draw one episode's state on ``ax``: ``positions`` (N, 2), ``pairs`` (L, 2) the links of
    A, ``link_up`` (L,), ``obstacles`` (M, 2), ``headings`` (N,) or ``None``, ``trails``
    (T, N, 2) past positions or ``None``, ``walls`` as :func:`walls_of` gives them."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    n = positions.shape[0]
    if walls:
        draw_walls(ax, walls)
    if trails is not None and len(trails) > 1:
        ax.add_collection(LineCollection(trails.transpose(1, 0, 2), lw=0.6, color="0.75"))
    if len(pairs):
        segments = positions[pairs]
        ax.add_collection(LineCollection(segments[link_up], color="tab:blue", lw=1.2))
        ax.add_collection(LineCollection(segments[~link_up], color="tab:red", lw=1.2, ls="--"))
    colors = np.where(np.isin(np.arange(n), leader), "tab:green", "tab:blue")     # leader: one, or several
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
              trails=None, limits=None, title: str = "", size=(480, 480), walls=()) -> np.ndarray:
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
               headings=headings, trails=trails, walls=walls)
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
