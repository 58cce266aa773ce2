"""Figures of one run, from its trajectory arrays (batch element 0).

* ``snapshots.png``: before, during and after the encounter, links of A drawn solid when
  up and dashed red when broken (as Fig. 5(a)-(c)); where the trajectory has ``headings``
  (a unicycle), each agent's heading as an arrow ending at its controlled point, its shaft
  along the robot body toward the axle;
* ``formation_error.png``: max and RMS formation error against time;
* ``formation_error_xy.png``: each follower's x and y formation error against time (the
  paper's Figs. 5(d) and 6(c)); for a swarm, the median and the 5-95 % band over agents;
* ``links.png``: link-status timeline, one row per link of A; the maximum outage the
  graph tolerates (its resilience), when given, is marked where it was exceeded;
* ``clearance.png``: nearest agent-obstacle distance against time, with the collision
  and protection radii.

Every figure uses constrained layout (no clipped labels) and can be written as PNG, PDF or
SVG. A swarm's snapshots (more than ``SWARM_MIN`` agents) show the agents' density, a
subsample of them, and only the links near an obstacle (and every link down).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reformation.core.spatial import nearest_distance
from reformation.core.links import links_down
from reformation.outputs.frames import draw_walls, walls_of

# Above this many agents (links) the figures drop per-agent labels (per-link rows) and draw
# lines as collections, so a swarm's figures take seconds, not minutes.
LABEL_MAX = 40
# Length of a heading arrow, as a fraction of the larger axis span of the snapshot panels
# (the figure does not know the robot's projection distance l).
HEADING_ARROW = 0.04
# Above this many agents a snapshot is a swarm's: the agents' density, a subsample of them,
# and only the links within SWARM_LINK_RANGE (m) of an obstacle (and every link down).
SWARM_MIN = 400
SWARM_SHOWN = 1500
SWARM_LINK_RANGE = 3.0

__all__ = ["save_figures", "encounter_times", "FIGURE_FORMATS"]


def _mpl():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def encounter_times(traj: dict, metrics: dict) -> tuple[float, float, float]:
    """(before, during, after) times for the snapshots.

    During: the moment most arcs were down after settling, else the closest approach.
    Before: 10 s before avoidance first acted after settling (or the settle time).
    After: the end of the run.
    """
    t = traj["t"]
    up = traj["up"][:, 0]
    settle = metrics.get("settle_time") or 0.0
    post = t >= settle
    down = (~up).sum(axis=1) * post
    if down.max() > 0:
        during = t[int(np.argmax(down))]
    elif "leader_of" in traj:                                      # several formations: their closest approach
        p, f = traj["positions"][:, 0], np.asarray(traj["leader_of"])
        d = np.linalg.norm(p[:, :, None] - p[:, None, :], axis=-1)
        d = np.where(f[:, None] != f[None, :], d, np.inf).min(axis=(1, 2))
        during = t[int(np.argmin(np.where(post, d, np.inf)))]
    elif traj["obstacles"].shape[2]:
        d = nearest_distance(traj["positions"][:, 0], traj["obstacles"][:, 0]).min(axis=1)   # time as the batch axis
        during = t[int(np.argmin(np.where(post, d, np.inf)))]
    else:
        during = t[len(t) // 2]
    active = (np.linalg.norm(traj["u_obs"][:, 0], axis=-1) > 0).any(axis=1) & post
    first = t[int(np.argmax(active))] if active.any() else during
    before = max(settle, min(first, during) - 10.0)
    return float(before), float(during), float(t[-1])


def _index(t, when):
    return int(np.argmin(np.abs(t - when)))


def save_figures(traj: dict, metrics: dict, out_dir: Path, *, title: str = "", protection_radius: float | None = None,
                 collision_radius: float | None = None, predicted_resilience: int | None = None,
                 formats=("png",), snapshots=None) -> list[Path]:
    """Write the figures of the module docstring in each of ``formats`` (``png``, ``pdf``,
    ``svg``); ``snapshots``: the times (s) of the snapshot panels (default: before, during and
    after the encounter, :func:`encounter_times`). Returns the files written."""
    plt = _mpl()
    t_all = traj["t"]
    if snapshots is not None:
        from reformation.config.validation import InputError

        times = [float(x) for x in snapshots]
        bad = [x for x in times if not (t_all[0] - 1e-9 <= x <= t_all[-1] + 1e-9)]
        if not times or bad:
            raise InputError(f"snapshots must be times within the run, 0 to {t_all[-1]:g} s; got {bad or times}")
    out_dir = Path(out_dir)
    t = traj["t"]
    pos = traj["positions"][:, 0]
    obs = traj["obstacles"][:, 0]
    up = traj["up"][:, 0]
    pairs = traj["link_pairs"]
    link_of_arc = traj["link_of_arc"]
    leader = int(traj["leader"])
    n = pos.shape[1]
    leader_of = np.asarray(traj["leader_of"], int) if "leader_of" in traj else np.full(n, leader)   # several formations
    leaders = np.unique(leader_of)
    link_up = ~links_down(up, link_of_arc, len(pairs))
    headings = traj["headings"][:, 0] if "headings" in traj else None
    walls = walls_of(traj)
    written = []

    # snapshots
    if snapshots is None:
        times, labels = encounter_times(traj, metrics), ("before", "during", "after")
    else:
        labels = tuple(f"t = {x:g} s" for x in times)
    fig, axes = plt.subplots(1, len(times), figsize=(5 * len(times), 5.6), sharex=True, sharey=True,
                             layout="constrained", squeeze=False)
    axes = axes[0]
    lo = np.minimum(pos.reshape(-1, 2).min(0), obs.reshape(-1, 2).min(0) if obs.size else np.inf) - 1
    hi = np.maximum(pos.reshape(-1, 2).max(0), obs.reshape(-1, 2).max(0) if obs.size else -np.inf) + 1
    from matplotlib.collections import LineCollection

    small = n <= LABEL_MAX
    swarm = n > SWARM_MIN
    for ax, label, when in zip(axes, labels, times):
        k = _index(t, when)
        if walls:
            draw_walls(ax, walls)
        ax.add_collection(LineCollection(pos[: k + 1].transpose(1, 0, 2), lw=0.6, color="0.75"))
        if obs.size:
            ax.add_collection(LineCollection(obs[: k + 1].transpose(1, 0, 2), lw=0.6, ls=":", color="tab:orange"))
        segments = pos[k][pairs]                                   # (L, 2, 2)
        lw = 1.2 if small else 0.5
        shown_up = link_up[k]
        if swarm and obs.size:                                     # a swarm: only the links near an obstacle
            near = nearest_distance(segments.mean(axis=1)[None], obs[k][None])[0] <= SWARM_LINK_RANGE
            shown_up = shown_up & near
        ax.add_collection(LineCollection(segments[shown_up], color="tab:blue", lw=lw))
        ax.add_collection(LineCollection(segments[~link_up[k]], color="tab:red", lw=lw, ls="--"))
        colors = np.where(np.isin(np.arange(n), leaders), "tab:green", "tab:blue")
        if swarm:                                                  # density of all agents, and a subsample drawn
            ax.hexbin(pos[k, :, 0], pos[k, :, 1], gridsize=40, cmap="Greys", mincnt=1, alpha=0.5, zorder=1)
            pick = np.unique(np.concatenate([np.linspace(0, n - 1, SWARM_SHOWN).astype(int), leaders]))
            ax.scatter(pos[k, pick, 0], pos[k, pick, 1], c=colors[pick], zorder=3, s=2)
        else:
            ax.scatter(pos[k, :, 0], pos[k, :, 1], c=colors, zorder=3, s=40 if small else max(1.0, 4000 / n))
        if headings is not None:
            _draw_headings(ax, pos[k], headings[k], HEADING_ARROW * float(np.max(hi - lo)), small)
        if small:
            for a in range(n):
                ax.annotate(str(a + 1), pos[k, a], textcoords="offset points", xytext=(4, 4), fontsize=9)
        if obs.size:
            ax.scatter(obs[k, :, 0], obs[k, :, 1], marker="X", color="tab:orange", s=80, zorder=4)
            if protection_radius:
                for o in obs[k]:
                    ax.add_patch(plt.Circle(o, protection_radius, fill=False, ls=":", color="tab:orange"))
        ax.set_title(f"{label}: t = {t[k]:.1f} s" if snapshots is None else label)
        ax.set_aspect("equal")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_xlabel("x [m]")
    axes[0].set_ylabel("y [m]")
    fig.suptitle(title)
    fig.legend(handles=_snapshot_legend(protection_radius, swarm), loc="outside lower center", ncols=4,
               fontsize="small", frameon=False)
    written += _save(fig, out_dir / "snapshots.png", plt, formats)

    # formation error
    err = traj["error"][:, 0]
    fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
    ax.plot(t, err.max(axis=1), label="max over agents")
    ax.plot(t, np.sqrt((err ** 2).mean(axis=1)), label="RMS over agents")
    if len(leaders) > 1:                                           # several formations: each one's max
        for lead in leaders:
            ax.plot(t, err[:, leader_of == lead].max(axis=1), lw=0.8, ls="--",
                    label=f"max over agent {lead + 1}'s formation")
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|p_i - p_leader - Delta_i| [m]")
    ax.set_title(f"{title}: formation error")
    ax.legend()
    ax.grid(alpha=0.3)
    written += _save(fig, out_dir / "formation_error.png", plt, formats)

    # per-agent x and y error (the paper's Figs. 5(d), 6(c))
    xi = pos - np.asarray(traj["offsets"], float)[None]
    exy = xi - xi[:, leader_of]                                    # (T, N, 2): from each agent's own leader
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, layout="constrained")
    for d, (ax, name) in enumerate(zip(axs, ("x", "y"))):
        if n <= LABEL_MAX:
            for a in range(n):
                if a not in leaders:
                    ax.plot(t, exy[:, a, d], lw=1, label=f"agent {a + 1}")
        else:
            lo_q, med, hi_q = np.percentile(exy[:, :, d], [5, 50, 95], axis=1)
            ax.fill_between(t, lo_q, hi_q, alpha=0.3, label="5-95 % of agents")
            ax.plot(t, med, lw=1, label="median")
        ax.set_ylabel(f"{name} error [m]")
        ax.grid(alpha=0.3)
    axs[-1].set_xlabel("t [s]")
    axs[0].set_title(f"{title}: per-agent formation error, (p_i - Delta_i) - (p_leader - Delta_leader)")
    axs[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", borderaxespad=0.0)
    written += _save(fig, out_dir / "formation_error_xy.png", plt, formats)

    # link timeline: a row per link, or for many links the count of links down
    per_link = len(pairs) <= LABEL_MAX
    fig, ax = plt.subplots(figsize=(8, 1.2 + 0.35 * max(len(pairs), 1)) if per_link else (8, 4), layout="constrained")
    if per_link:
        for li, (i, j) in enumerate(pairs):
            down = ~link_up[:, li]
            ax.fill_between(t, li - 0.4, li + 0.4, where=~down, color="tab:blue", step="mid", lw=0)
            ax.fill_between(t, li - 0.4, li + 0.4, where=down, color="tab:red", step="mid", lw=0)
        ax.set_yticks(range(len(pairs)), [f"{i + 1}-{j + 1}" for i, j in pairs])
        top = len(pairs) - 0.5
    else:
        ax.step(t, (~link_up).sum(axis=1), where="mid", color="tab:red", label=f"links down (of {len(pairs)})")
        ax.set_ylabel("links of A down")
        top = max(1, int((~link_up).sum(axis=1).max()))
    ax.set_xlabel("t [s]")
    if predicted_resilience is not None:
        outage = (~up).sum(axis=1)
        settled_at = metrics.get("settle_time")
        over = (outage > predicted_resilience) & (t >= (settled_at if settled_at is not None else np.inf))
        if over.any():
            ax.fill_between(t, -0.5 if per_link else 0, top, where=over, color="k", alpha=0.15, step="mid", lw=0,
                            label=f"arcs down > resilience {predicted_resilience}")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=8)
    settle = metrics.get("settle_time")
    if settle is not None:
        ax.axvline(settle, color="k", ls=":", lw=1)
    ax.set_title(f"{title}: links of A (blue up, red down; dotted: settled)" if per_link
                 else f"{title}: links of A down (dotted: settled)")
    written += _save(fig, out_dir / "links.png", plt, formats)

    # clearance
    fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
    if obs.size:
        d = nearest_distance(pos, obs).min(axis=1)                 # time as the batch axis
        ax.plot(t, d, label="nearest agent-obstacle")
        if collision_radius is not None:
            ax.axhline(collision_radius, color="tab:red", ls="--", label=f"collision radius {collision_radius:g} m")
        if protection_radius is not None:
            ax.axhline(protection_radius, color="tab:orange", ls=":", label=f"protection radius {protection_radius:g} m")
    if walls:                                                      # signed: negative inside a wall
        from reformation.core.walls import make_walls, nearest_wall

        geometry = make_walls([{"shape": "polygon" if s else "polyline", "points": p, "thickness": h}
                               for p, s, h in walls])
        near, _ = nearest_wall(pos.reshape(-1, 2), geometry)
        ax.plot(t, near.reshape(pos.shape[:2]).min(axis=1), color="0.3", label="nearest agent-wall (signed)")
    if obs.size or walls:
        ax.set_yscale("symlog", linthresh=1e-2) if walls else ax.set_yscale("log")
        ax.legend()
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    wall_text = f", walls {metrics['min_wall_clearance']:.3f} m" if metrics.get("min_wall_clearance") is not None else ""
    ax.set_title(f"{title}: clearance (min {metrics.get('min_clearance') or float('nan'):.3f} m{wall_text})")
    ax.grid(alpha=0.3)
    written += _save(fig, out_dir / "clearance.png", plt, formats)
    return written


def _snapshot_legend(protection_radius, swarm: bool) -> list:
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="tab:blue", lw=1.2, label="link up" + (" (near an obstacle)" if swarm else "")),
               Line2D([], [], color="tab:red", lw=1.2, ls="--", label="link down"),
               Line2D([], [], color="tab:blue", marker="o", ls="", label="agent"),
               Line2D([], [], color="tab:green", marker="o", ls="", label="leader"),
               Line2D([], [], color="0.75", lw=0.8, label="agent tracks"),
               Line2D([], [], color="tab:orange", marker="X", ls=":", lw=0.8, label="obstacle and its track")]
    if protection_radius:
        handles.append(Line2D([], [], color="tab:orange", marker="o", markerfacecolor="none", markersize=10, ls="",
                              label=f"protection radius {protection_radius:g} m"))
    if swarm:
        handles.append(Line2D([], [], color="0.5", marker="h", ls="", alpha=0.5, label="agent density"))
    return handles


def _draw_headings(ax, points: np.ndarray, theta: np.ndarray, length: float, small: bool):
    """One ``quiver`` of the headings ``theta`` ``(N,)`` at ``points`` ``(N, 2)``: arrows of
    ``length`` (data units) along ``(cos theta, sin theta)`` with the tip at each point, the
    shaft lying on the robot body behind it. Returns the ``Quiver``."""
    return ax.quiver(points[:, 0], points[:, 1], length * np.cos(theta), length * np.sin(theta),
                     angles="xy", scale_units="xy", scale=1, pivot="tip", color="0.15", zorder=4,
                     width=0.006 if small else 0.002, headwidth=3, headlength=4, headaxislength=3.5)


#: Figure formats a run can write.
FIGURE_FORMATS = ("png", "pdf", "svg")


def _save(fig, path: Path, plt, formats=("png",)) -> list[Path]:
    """``fig`` as ``path`` with each suffix of ``formats`` (each file written whole)."""
    from reformation.outputs.save import atomic_write_bytes
    import io

    written = []
    for fmt in formats:
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=150 if fmt == "png" else None)
        target = Path(path).with_suffix(f".{fmt}")
        atomic_write_bytes(target, buf.getvalue())
        written.append(target)
    plt.close(fig)
    return written
