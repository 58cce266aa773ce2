"""Figures of one run, from its trajectory arrays (batch element 0).

* ``snapshots.png``: before, during and after the encounter, links of A drawn solid when
  up and dashed red when broken (as Fig. 5(a)-(c)); where the trajectory has ``headings``
  (a unicycle), each agent's heading as an arrow ending at its controlled point, its shaft
  along the robot body toward the axle;
* ``formation_error.png``: max and RMS formation error against time (Fig. 5(d));
* ``links.png``: link-status timeline, one row per link of A; the maximum outage the
  graph tolerates (its resilience), when given, is marked where it was exceeded;
* ``clearance.png``: nearest agent-obstacle distance against time, with the collision
  and protection radii.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reformation.core.spatial import nearest_distance
from reformation.core.links import links_down

# Above this many agents (links) the figures drop per-agent labels (per-link rows) and draw
# lines as collections, so a swarm's figures take seconds, not minutes.
LABEL_MAX = 40
# Length of a heading arrow, as a fraction of the larger axis span of the snapshot panels
# (the figure does not know the robot's projection distance l).
HEADING_ARROW = 0.04

__all__ = ["save_figures", "encounter_times"]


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
                 collision_radius: float | None = None, predicted_resilience: int | None = None) -> list[Path]:
    plt = _mpl()
    out_dir = Path(out_dir)
    t = traj["t"]
    pos = traj["positions"][:, 0]
    obs = traj["obstacles"][:, 0]
    up = traj["up"][:, 0]
    pairs = traj["link_pairs"]
    link_of_arc = traj["link_of_arc"]
    leader = int(traj["leader"])
    n = pos.shape[1]
    link_up = ~links_down(up, link_of_arc, len(pairs))
    headings = traj["headings"][:, 0] if "headings" in traj else None
    written = []

    # snapshots
    times = encounter_times(traj, metrics)
    fig, axes = plt.subplots(1, 3, figsize=(15, 5), sharex=True, sharey=True)
    lo = np.minimum(pos.reshape(-1, 2).min(0), obs.reshape(-1, 2).min(0) if obs.size else np.inf) - 1
    hi = np.maximum(pos.reshape(-1, 2).max(0), obs.reshape(-1, 2).max(0) if obs.size else -np.inf) + 1
    from matplotlib.collections import LineCollection

    small = n <= LABEL_MAX
    for ax, label, when in zip(axes, ("before", "during", "after"), times):
        k = _index(t, when)
        ax.add_collection(LineCollection(pos[: k + 1].transpose(1, 0, 2), lw=0.6, color="0.75"))
        if obs.size:
            ax.add_collection(LineCollection(obs[: k + 1].transpose(1, 0, 2), lw=0.6, ls=":", color="tab:orange"))
        segments = pos[k][pairs]                                   # (L, 2, 2)
        lw = 1.2 if small else 0.5
        ax.add_collection(LineCollection(segments[link_up[k]], color="tab:blue", lw=lw))
        ax.add_collection(LineCollection(segments[~link_up[k]], color="tab:red", lw=lw, ls="--"))
        colors = np.where(np.arange(n) == leader, "tab:green", "tab:blue")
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
        ax.set_title(f"{label}: t = {t[k]:.1f} s")
        ax.set_aspect("equal")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_xlabel("x [m]")
    axes[0].set_ylabel("y [m]")
    fig.suptitle(f"{title}  (solid: link up, dashed red: broken, X: obstacle)")
    fig.tight_layout()
    written.append(_save(fig, out_dir / "snapshots.png", plt))

    # formation error
    err = traj["error"][:, 0]
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, err.max(axis=1), label="max over agents")
    ax.plot(t, np.sqrt((err ** 2).mean(axis=1)), label="RMS over agents")
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|p_i - p_leader - Delta_i| [m]")
    ax.set_title(f"{title}: formation error")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    written.append(_save(fig, out_dir / "formation_error.png", plt))

    # link timeline: a row per link, or for many links the count of links down
    per_link = len(pairs) <= LABEL_MAX
    fig, ax = plt.subplots(figsize=(8, 1.2 + 0.35 * max(len(pairs), 1)) if per_link else (8, 4))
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
    fig.tight_layout()
    written.append(_save(fig, out_dir / "links.png", plt))

    # clearance
    fig, ax = plt.subplots(figsize=(8, 4))
    if obs.size:
        d = nearest_distance(pos, obs).min(axis=1)                 # time as the batch axis
        ax.plot(t, d, label="nearest agent-obstacle")
        if collision_radius is not None:
            ax.axhline(collision_radius, color="tab:red", ls="--", label=f"collision radius {collision_radius:g} m")
        if protection_radius is not None:
            ax.axhline(protection_radius, color="tab:orange", ls=":", label=f"protection radius {protection_radius:g} m")
        ax.set_yscale("log")
        ax.legend()
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.set_title(f"{title}: clearance (min {metrics.get('min_clearance') or float('nan'):.3f} m)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    written.append(_save(fig, out_dir / "clearance.png", plt))
    return written


def _draw_headings(ax, points: np.ndarray, theta: np.ndarray, length: float, small: bool):
    """One ``quiver`` of the headings ``theta`` ``(N,)`` at ``points`` ``(N, 2)``: arrows of
    ``length`` (data units) along ``(cos theta, sin theta)`` with the tip at each point, the
    shaft lying on the robot body behind it. Returns the ``Quiver``."""
    return ax.quiver(points[:, 0], points[:, 1], length * np.cos(theta), length * np.sin(theta),
                     angles="xy", scale_units="xy", scale=1, pivot="tip", color="0.15", zorder=4,
                     width=0.006 if small else 0.002, headwidth=3, headlength=4, headaxislength=3.5)


def _save(fig, path: Path, plt) -> Path:
    from reformation.outputs.save import atomic_write_bytes
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return path
