"""The avoidance atlas: where each law keeps an encounter safe, from a sweep's dataset.

For a study over two axes (any two design keys, e.g. ``encounter.approach_angle`` and
``encounter.miss_distance``) and several laws, per law and per cell of the two axes
(episodes pooled over any other key):

* ``collision``: the share of episodes with a contact (``collisions > 0``), with its 95%
  Wilson interval (``collision_low``, ``collision_high``);
* ``break``: the share with a link broken after settling (``links_broken > 0``), with its
  Wilson interval; ``restored``: the share with the formation restored at the end
  (``formation_restored``), with its interval; ``restored_given_break``: the share restored
  among the ``broke`` episodes whose links broke, with its interval;
* the minimum clearance's median and 5th percentile;
* the recovery time (``recovery_time``: from the first link break to the time all links are
  back for good), over the ``recovery_n`` episodes where links broke and all came back: its
  mean, median with a distribution-free 95% interval (:func:`median_interval`, from order
  statistics) and 90th percentile;
* :func:`atlas_figures`: one heat map of the collision probability per law with its
  iso-lines (5% and 50%), and the difference of each law from the first (``paper``); where
  links break, one of the link-break probability;
* :func:`atlas_markdown`: the per-law table (pooled over the cells, with intervals: the worst
  cell, the share of cells that are safe, meaning a Wilson upper bound below 5%; the link
  rates and the recovery time) and the per-cell tables of collision rates; where links break,
  per-cell tables of the link-break rate and of restoration and recovery time.

Pooled rates: every cell of a slice has the same number of episodes, so the pooled rate is
the mean over the cells, and the Wilson interval of the pooled count is conservative for it
(a stratified sample's variance is at most the binomial variance of the pooled share).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reformation.studies.summary import _column, wilson

__all__ = ["atlas_cells", "atlas_figures", "atlas_markdown", "atlas_summary", "median_interval", "SAFE_UPPER"]

#: A cell is *safe* for a law when the upper end of its collision rate's 95% interval is below this.
SAFE_UPPER = 0.05


def median_interval(values, confidence: float = 0.95) -> tuple[float, float]:
    """A distribution-free interval for the median of the distribution ``values`` were drawn
    from: the order statistics ``(x_(j), x_(n + 1 - j))`` (1-based, sorted) with the largest
    ``j`` such that ``P(B <= j - 1) <= (1 - confidence) / 2``, ``B ~ Binomial(n, 1/2)``; its
    coverage is ``1 - 2 P(B <= j - 1) >= confidence``. NaNs are dropped; ``(nan, nan)`` when no
    ``j`` qualifies (fewer than 6 values at 95%).

    >>> median_interval([float(v) for v in range(1, 11)])      # n = 10: x_(2), x_(9), 97.9%
    (2.0, 9.0)
    """
    from scipy.stats import binom

    x = np.sort(np.asarray(values, float))
    x = x[~np.isnan(x)]
    n = x.size
    alpha = (1.0 - confidence) / 2
    j = 0
    while j + 1 <= (n + 1) // 2 and binom.cdf(j, n, 0.5) <= alpha:     # P(B <= (j + 1) - 1)
        j += 1
    if j == 0:
        return float("nan"), float("nan")
    return float(x[j - 1]), float(x[n - j])


#: The per-cell fields of :func:`atlas_cells`.
FIELDS = ("collision", "collision_low", "collision_high", "break", "break_low", "break_high", "restored",
          "restored_low", "restored_high", "broke", "restored_given_break", "restored_given_break_low",
          "restored_given_break_high", "clearance_median", "clearance_p05", "recovery_mean", "recovery_median",
          "recovery_low", "recovery_high", "recovery_p90", "recovery_n", "episodes")


def _rates(hit, broke, restored, clearance, recovery) -> dict:
    """The fields of one group of episodes (boolean arrays, clearance and recovery floats)."""
    n = hit.size
    k, kb, kr = int(hit.sum()), int(broke.sum()), int(restored.sum())
    krb = int((restored & broke).sum())
    rec = recovery[~np.isnan(recovery)]
    out = {"episodes": n, "collision": k / n, "break": kb / n, "restored": kr / n, "broke": kb,
           "clearance_median": float(np.median(clearance)), "clearance_p05": float(np.quantile(clearance, 0.05)),
           "recovery_n": rec.size}
    out["collision_low"], out["collision_high"] = wilson(k, n)
    out["break_low"], out["break_high"] = wilson(kb, n)
    out["restored_low"], out["restored_high"] = wilson(kr, n)
    if kb:
        out["restored_given_break"] = krb / kb
        out["restored_given_break_low"], out["restored_given_break_high"] = wilson(krb, kb)
    if rec.size:
        out["recovery_mean"], out["recovery_median"] = float(rec.mean()), float(np.median(rec))
        out["recovery_p90"] = float(np.quantile(rec, 0.9))
        out["recovery_low"], out["recovery_high"] = median_interval(rec)
    return out


def _episode_columns(table):
    return (_column(table, "collisions") > 0, _column(table, "links_broken") > 0,
            _column(table, "formation_restored").astype(bool), _column(table, "min_clearance").astype(float),
            _column(table, "recovery_time").astype(float))


def atlas_cells(table, x: str, y: str) -> dict:
    """``{law: {"x": xs, "y": ys, field: (len(ys), len(xs)) array}}`` over the values of
    ``x`` and ``y`` in the dataset (:data:`FIELDS`, the module docstring); NaN where a cell
    has no episodes (or a field no value: no breaks, no recoveries)."""
    laws = list(dict.fromkeys(_column(table, "law").tolist()))
    law_col = _column(table, "law")
    xv, yv = _column(table, x).astype(float), _column(table, y).astype(float)
    xs, ys = np.unique(xv), np.unique(yv)
    columns = _episode_columns(table)
    out = {}
    for law in laws:
        fields = {name: np.full((len(ys), len(xs)), np.nan) for name in FIELDS}
        mine = law_col == law
        for i, yy in enumerate(ys):
            for j, xx in enumerate(xs):
                idx = np.flatnonzero(mine & (xv == xx) & (yv == yy))
                if not idx.size:
                    continue
                for name, v in _rates(*(c[idx] for c in columns)).items():
                    fields[name][i, j] = v
        out[law] = {"x": xs, "y": ys, **fields}
    return out


def atlas_summary(table) -> dict:
    """``{law: fields}``: the fields of :func:`atlas_cells` over all of a law's episodes
    (pooled over the cells)."""
    law_col = _column(table, "law")
    columns = _episode_columns(table)
    return {law: _rates(*(c[law_col == law] for c in columns))
            for law in dict.fromkeys(law_col.tolist())}


def _label(key: str) -> str:
    names = {"encounter.approach_angle": "approach angle [deg]", "encounter.miss_distance": "miss distance [m]",
             "encounter.speed_ratio": "obstacle / agent speed", "encounter.relative_speed": "relative speed [m/s]",
             "sensing.sampling_period": "sampling period t_s [s]", "sensing.noise_std": "sensing noise std [m]"}
    return names.get(key, key)


def atlas_figures(table, x: str, y: str, out_prefix, *, formats=("png",)) -> list[Path]:
    """Write ``<out_prefix>-collision.<fmt>`` (a heat map per law, iso-lines at 5% and 50%),
    ``<out_prefix>-difference.<fmt>`` (each law minus the first) and, where links broke,
    ``<out_prefix>-links.<fmt>`` (the link-break probability per law); returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = atlas_cells(table, x, y)
    laws = list(cells)
    out_prefix = Path(out_prefix)

    def maps(shown, values, lo, hi, cmap, title, label, iso, suffix):
        """One heat map per law of ``shown`` (``values(c)`` of its cells), in one figure."""
        cols = min(3, len(shown))
        rows = -(-len(shown) // cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), layout="constrained", squeeze=False)
        for ax, law in zip(axes.flat, shown):
            c = cells[law]
            im = _heat(ax, c, values(c), lo, hi, cmap)
            if iso:
                _iso(ax, c, values(c))
            ax.set_title(title(law))
            ax.set_xlabel(_label(x))
            ax.set_ylabel(_label(y))
        for ax in list(axes.flat)[len(shown):]:
            ax.set_visible(False)
        fig.colorbar(im, ax=axes, shrink=0.8, label=label)
        return _save(fig, out_prefix.with_name(out_prefix.name + suffix), formats, plt)

    paths = maps(laws, lambda c: c["collision"], 0.0, 1.0, "viridis", lambda law: f"{law}: P(collision)",
                 "collision probability (white: 5% and 50% iso-lines)", True, "-collision")
    base, others = laws[0], laws[1:]
    if others:
        paths += maps(others, lambda c: c["collision"] - cells[base]["collision"], -1.0, 1.0, "RdBu_r",
                      lambda law: f"{law} - {base}", f"collision probability minus {base}'s (blue: safer)", False,
                      "-difference")
    if links_broke(table):
        paths += maps(laws, lambda c: c["break"], 0.0, 1.0, "magma", lambda law: f"{law}: P(link break)",
                      "link-break probability (white: 5% and 50% iso-lines)", True, "-links")
    return paths


def _coords(v: np.ndarray) -> tuple[np.ndarray, bool]:
    """Where the values of an axis go on the map: at their values when evenly spaced, else at
    0, 1, 2, ... (labelled with the values), so that cells of a geometric axis (0.05, 0.1, ...,
    0.8) are the same size."""
    v = np.asarray(v, float)
    if len(v) < 3 or np.allclose(np.diff(v), v[1] - v[0], rtol=1e-9, atol=0):
        return v, False
    return np.arange(len(v), dtype=float), True


def _heat(ax, c, values, lo, hi, cmap):
    (xs, x_indexed), (ys, y_indexed) = _coords(c["x"]), _coords(c["y"])
    im = ax.pcolormesh(_edges(xs), _edges(ys), values, vmin=lo, vmax=hi, cmap=cmap, shading="flat")
    if x_indexed:
        ax.set_xticks(xs, [f"{v:g}" for v in c["x"]])
    if y_indexed:
        ax.set_yticks(ys, [f"{v:g}" for v in c["y"]])
    for i, yy in enumerate(ys):
        for j, xx in enumerate(xs):
            v = values[i, j]
            if np.isfinite(v):
                ax.text(xx, yy, f"{100 * v:.0f}", ha="center", va="center", fontsize=7,
                        color="white" if (v - lo) / (hi - lo) < 0.5 else "black")
    return im


def _iso(ax, c, values):
    if len(c["x"]) > 1 and len(c["y"]) > 1 and np.isfinite(values).all():
        ax.contour(_coords(c["x"])[0], _coords(c["y"])[0], values, levels=[0.05, 0.5], colors="white",
                   linewidths=[1.5, 0.8], linestyles=["solid", "dashed"])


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


def _pct(v) -> str:
    return "-" if not np.isfinite(v) else f"{100 * v:.1f}"


def _bound(v) -> str:
    """A rate or an interval's end in percent: two decimals within a point of 0 or 100 (a
    bound of 0.03% and one of 0.2% say different things, and 99.96% is not 100%), else one."""
    if not np.isfinite(v):
        return "-"
    if 0 < v < 5e-5 or 1 - 5e-5 < v < 1:          # not 0 or 100 at two decimals either
        return "<0.01" if v < 0.5 else ">99.99"
    return f"{100 * v:.2f}" if min(v, 1 - v) < 0.01 else f"{100 * v:.1f}"


def _rate(c, name, at=None) -> str:
    """``"r% [lo, hi]"`` of field ``name`` (a cell ``at`` of the maps, or a pooled dict)."""
    get = (lambda f: c[f]) if at is None else (lambda f: c[f][at])
    if not np.isfinite(get(name)):
        return "-"
    return f"{_bound(get(name))}% [{_bound(get(name + '_low'))}, {_bound(get(name + '_high'))}]"


def _recovery(c, at=None) -> str:
    """``"median [lo, hi] s, 90%: p (n)"`` of the recovery time."""
    get = (lambda f: c[f]) if at is None else (lambda f: c[f][at])
    n = get("recovery_n")
    if not np.isfinite(n) or n == 0:
        return "- (0)"
    lo, hi = get("recovery_low"), get("recovery_high")
    ci = f" [{lo:.1f}, {hi:.1f}]" if np.isfinite(lo) else " [-]"
    return f"{get('recovery_median'):.1f}{ci}, 90%: {get('recovery_p90'):.1f} ({int(n):,})"


def links_broke(table) -> bool:
    """Whether any episode of the dataset broke a link (then the link tables and maps apply)."""
    return bool((_column(table, "links_broken") > 0).any())


def atlas_markdown(table, x: str, y: str) -> str:
    """The per-law summary (pooled over the cells, with 95% intervals) and the per-cell
    collision rates (percent); where links broke, the per-cell link-break rates with their
    intervals and the restoration and recovery times."""
    cells = atlas_cells(table, x, y)
    pooled = atlas_summary(table)
    lines = ["| law | episodes | P(collision), pooled [95% CI] | worst cell [95% CI] | safe cells | "
             "P(link break) [95% CI] | P(restored) [95% CI] | P(restored \\| link broke) [95% CI] (episodes) | "
             "recovery time [s]: median [95% CI], 90% (episodes) | min clearance median / 5% [m] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for law, c in cells.items():
        s = pooled[law]
        worst = np.nanargmax(c["collision"])
        wi = np.unravel_index(worst, c["collision"].shape)
        safe = np.nansum(c["collision_high"] < SAFE_UPPER)
        total = np.isfinite(c["collision"]).sum()
        given = f"{_rate(s, 'restored_given_break')} ({s['broke']:,})" if s["broke"] else "- (0)"
        lines.append(
            f"| {law} | {s['episodes']:,} | {_rate(s, 'collision')} | {_rate(c, 'collision', wi)} at {_label(x)} "
            f"{c['x'][wi[1]]:g}, {_label(y)} {c['y'][wi[0]]:g} | {int(safe)} of {int(total)} | "
            f"{_rate(s, 'break')} | {_rate(s, 'restored')} | {given} | {_recovery(s)} | "
            f"{np.nanmedian(c['clearance_median']):.3f} / {np.nanmin(c['clearance_p05']):.3f} |")
    out = ["\n".join(lines), ""]

    def grid(law, c, title, cell):
        head = f"| {law}: {title}; {_label(y)} \\ {_label(x)} | " + " | ".join(f"{v:g}" for v in c["x"]) + " |"
        rows = [head, "|---" * (len(c["x"]) + 1) + "|"]
        for i, yy in enumerate(c["y"]):
            rows.append(f"| {yy:g} | " + " | ".join(
                "-" if not np.isfinite(c["episodes"][i, j]) else cell(c, (i, j)) for j in range(len(c["x"]))) + " |")
        return "\n".join(rows)

    for law, c in cells.items():
        out += [grid(law, c, "P(collision) %", lambda c, at: _pct(c["collision"][at])), ""]
    if links_broke(table):
        for law, c in cells.items():
            out += [grid(law, c, "P(link break) % [95% CI]",
                         lambda c, at: _rate(c, "break", at).replace("%", "")), ""]
        for law, c in cells.items():
            out += [grid(law, c, "P(restored \\| link broke) % (episodes); recovery time median [95% CI] s",
                         lambda c, at: "- (0)" if not c["broke"][at] else
                         f"{_bound(c['restored_given_break'][at])} ({int(c['broke'][at]):,}); " + (
                             "-" if not c["recovery_n"][at] else
                             f"{c['recovery_median'][at]:.1f} " + (
                                 f"[{c['recovery_low'][at]:.1f}, {c['recovery_high'][at]:.1f}]"
                                 if np.isfinite(c["recovery_low"][at]) else "[-]"))), ""]
    return "\n".join(out)
