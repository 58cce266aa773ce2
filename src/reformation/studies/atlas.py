"""The avoidance atlas: where each law keeps an encounter safe, from a sweep's dataset.

For a study over two axes (any two design keys, e.g. ``encounter.approach_angle`` and
``encounter.miss_distance``) and several laws, per law and per cell of the two axes
(episodes pooled over any other key):

* ``collision``: the share of episodes with a contact (``collisions > 0``), with its 95%
  Wilson interval; ``break`` and ``restored``: the shares with a link broken after settling
  (``links_broken > 0``) and with the formation restored at the end; the minimum clearance's
  median and 5th percentile; the mean recovery time where a link broke and came back;
* :func:`atlas_figures`: one heat map of the collision probability per law with its
  iso-lines (5% and 50%), and the difference of each law from the first (``paper``);
* :func:`atlas_markdown`: the per-law table (pooled over the cells: the worst cell, the
  share of cells that are safe, meaning a Wilson upper bound below 5%) and the per-cell
  table of collision rates.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reformation.studies.summary import _column, wilson

__all__ = ["atlas_cells", "atlas_figures", "atlas_markdown", "SAFE_UPPER"]

#: A cell is *safe* for a law when the upper end of its collision rate's 95% interval is below this.
SAFE_UPPER = 0.05


def atlas_cells(table, x: str, y: str) -> dict:
    """``{law: {"x": xs, "y": ys, field: (len(ys), len(xs)) array}}`` over the values of
    ``x`` and ``y`` in the dataset (module docstring for the fields)."""
    laws = list(dict.fromkeys(_column(table, "law").tolist()))
    law_col = _column(table, "law")
    xv, yv = _column(table, x).astype(float), _column(table, y).astype(float)
    xs, ys = np.unique(xv), np.unique(yv)
    hit = _column(table, "collisions") > 0
    broke = _column(table, "links_broken") > 0
    restored = _column(table, "formation_restored").astype(bool)
    clearance = _column(table, "min_clearance").astype(float)
    recovery = _column(table, "recovery_time").astype(float)
    out = {}
    for law in laws:
        fields = {name: np.full((len(ys), len(xs)), np.nan) for name in (
            "collision", "collision_low", "collision_high", "break", "restored", "clearance_median",
            "clearance_p05", "recovery_mean", "episodes")}
        mine = law_col == law
        for i, yy in enumerate(ys):
            for j, xx in enumerate(xs):
                idx = np.flatnonzero(mine & (xv == xx) & (yv == yy))
                if not idx.size:
                    continue
                k = int(hit[idx].sum())
                lo, hi = wilson(k, idx.size)
                rec = recovery[idx][~np.isnan(recovery[idx])]
                values = {"collision": k / idx.size, "collision_low": lo, "collision_high": hi,
                          "break": broke[idx].mean(), "restored": restored[idx].mean(),
                          "clearance_median": float(np.median(clearance[idx])),
                          "clearance_p05": float(np.quantile(clearance[idx], 0.05)),
                          "recovery_mean": float(rec.mean()) if rec.size else np.nan, "episodes": idx.size}
                for name, v in values.items():
                    fields[name][i, j] = v
        out[law] = {"x": xs, "y": ys, **fields}
    return out


def _label(key: str) -> str:
    names = {"encounter.approach_angle": "approach angle [deg]", "encounter.miss_distance": "miss distance [m]",
             "encounter.speed_ratio": "obstacle / agent speed", "encounter.relative_speed": "relative speed [m/s]",
             "sensing.sampling_period": "sampling period t_s [s]", "sensing.noise_std": "sensing noise std [m]"}
    return names.get(key, key)


def atlas_figures(table, x: str, y: str, out_prefix, *, formats=("png",)) -> list[Path]:
    """Write ``<out_prefix>-collision.<fmt>`` (a heat map per law, iso-lines at 5% and 50%)
    and ``<out_prefix>-difference.<fmt>`` (each law minus the first); returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = atlas_cells(table, x, y)
    laws = list(cells)
    out_prefix = Path(out_prefix)
    paths = []
    cols = min(3, len(laws))
    rows = -(-len(laws) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), layout="constrained", squeeze=False)
    for ax, law in zip(axes.flat, laws):
        c = cells[law]
        im = _heat(ax, c, c["collision"], 0.0, 1.0, "viridis")
        _iso(ax, c, c["collision"])
        ax.set_title(f"{law}: P(collision)")
        ax.set_xlabel(_label(x))
        ax.set_ylabel(_label(y))
    for ax in list(axes.flat)[len(laws):]:
        ax.set_visible(False)
    fig.colorbar(im, ax=axes, shrink=0.8, label="collision probability (white: 5% and 50% iso-lines)")
    paths += _save(fig, out_prefix.with_name(out_prefix.name + "-collision"), formats, plt)
    base = laws[0]
    others = laws[1:]
    if others:
        cols = min(3, len(others))
        rows = -(-len(others) // cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), layout="constrained", squeeze=False)
        for ax, law in zip(axes.flat, others):
            c = cells[law]
            im = _heat(ax, c, c["collision"] - cells[base]["collision"], -1.0, 1.0, "RdBu_r")
            ax.set_title(f"{law} - {base}")
            ax.set_xlabel(_label(x))
            ax.set_ylabel(_label(y))
        for ax in list(axes.flat)[len(others):]:
            ax.set_visible(False)
        fig.colorbar(im, ax=axes, shrink=0.8, label=f"collision probability minus {base}'s (blue: safer)")
        paths += _save(fig, out_prefix.with_name(out_prefix.name + "-difference"), formats, plt)
    return paths


def _heat(ax, c, values, lo, hi, cmap):
    xs, ys = c["x"], c["y"]
    im = ax.pcolormesh(_edges(xs), _edges(ys), values, vmin=lo, vmax=hi, cmap=cmap, shading="flat")
    for i, yy in enumerate(ys):
        for j, xx in enumerate(xs):
            v = values[i, j]
            if np.isfinite(v):
                ax.text(xx, yy, f"{100 * v:.0f}", ha="center", va="center", fontsize=7,
                        color="white" if (v - lo) / (hi - lo) < 0.5 else "black")
    return im


def _iso(ax, c, values):
    if len(c["x"]) > 1 and len(c["y"]) > 1 and np.isfinite(values).all():
        ax.contour(c["x"], c["y"], values, levels=[0.05, 0.5], colors="white", linewidths=[1.5, 0.8],
                   linestyles=["solid", "dashed"])


def _edges(v: np.ndarray) -> np.ndarray:
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def _save(fig, stem: Path, formats, plt) -> list[Path]:
    from reformation.core.files import atomic_write_bytes
    import io

    out = []
    for fmt in formats:
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=130)
        path = stem.with_suffix(f".{fmt}")
        atomic_write_bytes(path, buf.getvalue())
        out.append(path)
    plt.close(fig)
    return out


def atlas_markdown(table, x: str, y: str) -> str:
    """The per-law summary and the per-cell collision rates (percent, with the 95% interval)."""
    cells = atlas_cells(table, x, y)
    lines = ["| law | episodes | P(collision), pooled | worst cell [95% CI] | safe cells | P(link break) | "
             "P(restored) | min clearance median / 5% [m] |", "|---|---|---|---|---|---|---|---|"]
    for law, c in cells.items():
        n = np.nansum(c["episodes"])
        pooled = np.nansum(c["collision"] * c["episodes"]) / n
        worst = np.nanargmax(c["collision"])
        wi = np.unravel_index(worst, c["collision"].shape)
        safe = np.nansum(c["collision_high"] < SAFE_UPPER)
        total = np.isfinite(c["collision"]).sum()
        lines.append(
            f"| {law} | {int(n):,} | {100 * pooled:.1f}% | {100 * c['collision'][wi]:.1f}% "
            f"[{100 * c['collision_low'][wi]:.1f}, {100 * c['collision_high'][wi]:.1f}] at {_label(x)} "
            f"{c['x'][wi[1]]:g}, {_label(y)} {c['y'][wi[0]]:g} | {int(safe)} of {int(total)} | "
            f"{100 * np.nansum(c['break'] * c['episodes']) / n:.1f}% | "
            f"{100 * np.nansum(c['restored'] * c['episodes']) / n:.1f}% | "
            f"{np.nanmedian(c['clearance_median']):.3f} / {np.nanmin(c['clearance_p05']):.3f} |")
    out = ["\n".join(lines), ""]
    for law, c in cells.items():
        head = f"| {law}: {_label(y)} \\ {_label(x)} | " + " | ".join(f"{v:g}" for v in c["x"]) + " |"
        rows = [head, "|---" * (len(c["x"]) + 1) + "|"]
        for i, yy in enumerate(c["y"]):
            rows.append(f"| {yy:g} | " + " | ".join(
                "-" if not np.isfinite(c["collision"][i, j]) else
                f"{100 * c['collision'][i, j]:.1f}" for j in range(len(c["x"]))) + " |")
        out += ["\n".join(rows), ""]
    return "\n".join(out)
