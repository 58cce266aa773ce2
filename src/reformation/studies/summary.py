"""Per-cell aggregates of a sweep's dataset, and their plots (``reformation summarize DIR``).

For every cell (a law and its design values, over the cell's episodes):

* ``collision_rate``: the share of episodes with at least one agent-obstacle contact
  (``collisions > 0``), and ``restored_rate``: the share with ``formation_restored``; each
  with its 95 % Wilson score interval (``scipy.stats.binomtest(...).proportion_ci``),
  ``<rate>_low`` and ``<rate>_high``;
* for each metric of :data:`SUMMARY_METRICS`: ``<metric>_mean`` and ``<metric>_std``, the
  sample standard deviation (``ddof = 1``; undefined for one episode), over the episodes
  where the metric is defined, and ``<metric>_n``, how many those are (``recovery_time``
  is undefined where no link broke or none recovered).

The plots pool the episodes of cells that agree on the keys shown (so a heat map over two
keys of a three-key grid averages over the third), one panel per law: a heat map over the
first two keys that vary, curves with bands over one (the Wilson interval for a rate, one
standard deviation for a mean), bars when nothing varies. A key with more than
:data:`MAX_LEVELS` values (a random design) is cut into that many equal-width bins.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

__all__ = ["summarize", "summary_rows", "aggregate_columns", "markdown_summary", "summary_figures", "wilson", "SUMMARY_METRICS",
           "MAX_LEVELS"]

#: Metrics averaged per cell, in table order: (column, unit).
SUMMARY_METRICS = (
    ("min_clearance", "m"),
    ("min_agent_separation", "m"),
    ("links_broken", ""),
    ("recovery_time", "s"),
    ("final_formation_error", "m"),
    ("path_length", "m"),
    ("intervention_effort", "m"),
    ("min_wall_clearance", "m"),
    ("deadlocked_agents", ""),
)
#: The rates: (name, column, event).
RATES = (("collision_rate", "collisions", "collisions > 0"), ("restored_rate", "formation_restored", "restored"))
#: Distinct values of a key above which a plot bins it.
MAX_LEVELS = 8
#: The rows' columns that are not design keys.
_NOT_KEYS = ("cell", "law", "episode")


def wilson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of ``k`` successes in ``n`` trials (scipy's).

    >>> [round(x, 4) for x in wilson(0, 20)]
    [0.0, 0.1611]
    """
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def design_keys(table, study_keys=None) -> list[str]:
    """The design-key columns of a dataset: those of the resolved study when given, else
    the columns between ``episode`` and the first metric."""
    if study_keys is not None:
        return [k for k in study_keys if k in table.column_names]
    names = table.column_names
    first_metric = names.index("min_clearance") if "min_clearance" in names else len(names)
    return [n for n in names[names.index("episode") + 1:first_metric]]


def _column(table, name) -> np.ndarray:
    """A column as NumPy: floats with NaN for nulls; other types as objects."""
    col = table.column(name)
    import pyarrow as pa

    if pa.types.is_floating(col.type) or pa.types.is_integer(col.type) or pa.types.is_boolean(col.type):
        if col.null_count:
            return np.asarray([np.nan if v is None else v for v in col.to_pylist()], float)
        return col.to_numpy(zero_copy_only=False)
    return np.asarray(col.to_pylist(), dtype=object)


def _aggregate(rows: dict, idx: np.ndarray) -> dict:
    out = {"episodes": int(idx.size)}
    for name, column, _ in RATES:
        if column not in rows:
            continue
        v = rows[column][idx]
        k = int(np.sum(v > 0)) if column == "collisions" else int(np.sum(v.astype(bool)))
        lo, hi = wilson(k, idx.size)
        out[name], out[f"{name}_low"], out[f"{name}_high"] = k / idx.size, lo, hi
    for name, _ in SUMMARY_METRICS:
        if name not in rows:
            continue
        v = np.asarray(rows[name][idx], float)
        v = v[~np.isnan(v)]
        out[f"{name}_n"] = int(v.size)
        out[f"{name}_mean"] = float(v.mean()) if v.size else None
        out[f"{name}_std"] = float(v.std(ddof=1)) if v.size > 1 else None
    return out


def aggregate_columns(cols: dict) -> dict:
    """The aggregates of one batch of episodes (the columns of
    :func:`reformation.studies.study.run_cell`, NaN for no value): ``episodes``, the rates
    with their intervals, and each metric's mean, std and count, as :func:`summary_rows`."""
    n = len(cols["wall_time"]) if "wall_time" in cols else len(next(iter(cols.values())))
    return _aggregate({k: np.asarray(v) for k, v in cols.items() if k != "__null__"}, np.arange(n))


def _rows(table, keys) -> dict:
    names = ["cell", "law", *keys, *(c for _, c, _ in RATES), *(m for m, _ in SUMMARY_METRICS)]
    return {n: _column(table, n) for n in names if n in table.column_names}


def summary_rows(table, keys=None) -> list[dict]:
    """One dict per cell, in cell order: ``cell``, ``law``, the design keys, ``episodes``,
    the rates with their intervals and the metrics' mean, std and count (module docstring)."""
    keys = design_keys(table, keys)
    rows = _rows(table, keys)
    cells = rows["cell"].astype(np.int64)
    out = []
    for c in np.unique(cells):
        idx = np.flatnonzero(cells == c)
        first = idx[0]
        out.append({"cell": int(c), "law": rows["law"][first], **{k: _py(rows[k][first]) for k in keys},
                    **_aggregate(rows, idx)})
    return out


def _py(v):
    return v.item() if isinstance(v, np.generic) else v


def _fmt(x) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x)).lower()
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, float):
        if x.is_integer() and abs(x) < 1e6:
            return f"{x:g}"
        return f"{x:.3g}" if abs(x) < 1e-2 or abs(x) >= 1e4 else f"{x:.3f}"
    return str(x)


def markdown_summary(rows: list[dict], keys: list[str]) -> str:
    """The per-cell rows as a Markdown table: rates as ``share [low, high]``, metrics as
    ``mean ± std`` (and ``(n=...)`` where some episodes have no value)."""
    head = ["cell", "law", *keys, "episodes", "collision rate [95% CI]", "restored rate [95% CI]"]
    head += [f"{m} [{u}]" if u else m for m, u in SUMMARY_METRICS]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---:"] + ["---"] * (1 + len(keys)) +
                                                         ["---:"] * (len(head) - 2 - len(keys))) + "|"]
    for r in rows:
        cells = [str(r["cell"]), str(r["law"]), *(_fmt(r[k]) for k in keys), str(r["episodes"])]
        for name, _, _ in RATES:
            cells.append(f"{_fmt(r[name])} [{_fmt(r[name + '_low'])}, {_fmt(r[name + '_high'])}]"
                         if name in r else "-")
        for m, _ in SUMMARY_METRICS:
            mean, std, n = r.get(f"{m}_mean"), r.get(f"{m}_std"), r.get(f"{m}_n", 0)
            cell = "-" if mean is None else f"{_fmt(mean)} ± {_fmt(std)}"
            if mean is not None and n != r["episodes"]:
                cell += f" (n={n})"
            cells.append(cell)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _csv(rows: list[dict]) -> str:
    import csv

    cols = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: ("" if r.get(c) is None else r.get(c)) for c in cols})
    return buf.getvalue()


# --- figures -------------------------------------------------------------------------------


def _levels(values: np.ndarray):
    """(labels, codes): the distinct values of a key in order, or MAX_LEVELS bins of it."""
    if values.dtype == object:
        distinct = list(dict.fromkeys(values.tolist()))
        try:
            distinct = sorted(distinct)
        except TypeError:
            pass
        lookup = {v: i for i, v in enumerate(distinct)}
        return [str(v) for v in distinct], np.array([lookup[v] for v in values.tolist()]), None
    distinct = np.unique(values)
    if distinct.size <= MAX_LEVELS:
        return [_fmt(_py(v)) for v in distinct], np.searchsorted(distinct, values), distinct.astype(float)
    edges = np.linspace(float(distinct[0]), float(distinct[-1]), MAX_LEVELS + 1)
    codes = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, MAX_LEVELS - 1)
    centres = (edges[:-1] + edges[1:]) / 2
    return [_fmt(float(c)) for c in centres], codes, centres


def _pooled(rows: dict, idx: np.ndarray, what: str) -> tuple[float, float, float]:
    """(value, low, high) of ``what`` (a rate, or a metric's mean ± std) over rows ``idx``."""
    if idx.size == 0:
        return math.nan, math.nan, math.nan
    agg = _aggregate(rows, idx)
    if what in agg:
        return agg[what], agg[f"{what}_low"], agg[f"{what}_high"]
    mean, std = agg.get(f"{what}_mean"), agg.get(f"{what}_std")
    if mean is None:
        return math.nan, math.nan, math.nan
    std = 0.0 if std is None else std
    return mean, mean - std, mean + std


#: What the plots show: (quantity, title).
PLOTTED = (("collision_rate", "collision rate"), ("restored_rate", "restored rate"),
           ("min_clearance", "min clearance [m]"))


def summary_figures(table, out_dir, keys=None, *, formats=("png",)) -> list[Path]:
    """Write ``summary_<quantity>.<format>`` for each of :data:`PLOTTED` (see the module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from reformation.core.files import atomic_write_bytes

    keys = design_keys(table, keys)
    rows = _rows(table, keys)
    laws = list(dict.fromkeys(rows["law"].tolist()))
    varying = [k for k in keys if len(set(map(_hashable, rows[k].tolist()))) > 1]
    out = Path(out_dir)
    written = []
    for what, title in PLOTTED:
        if what in ("collision_rate", "restored_rate") and dict((n, c) for n, c, _ in RATES)[what] not in rows:
            continue
        if what not in ("collision_rate", "restored_rate") and what not in rows:
            continue
        if len(varying) >= 2:
            fig = _heatmaps(plt, rows, laws, varying[0], varying[1], what, title)
        elif len(varying) == 1:
            fig = _curves(plt, rows, laws, varying[0], what, title)
        else:
            fig = _bars(plt, rows, laws, what, title)
        for fmt in formats:
            buf = io.BytesIO()
            fig.savefig(buf, format=fmt, dpi=150)
            path = out / f"summary_{what}.{fmt}"
            atomic_write_bytes(path, buf.getvalue())
            written.append(path)
        plt.close(fig)
    return written


def _hashable(v):
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def _heatmaps(plt, rows, laws, kx, ky, what, title):
    xl, xc, _ = _levels(rows[kx])
    yl, yc, _ = _levels(rows[ky])
    rate = what.endswith("_rate")
    fig, axes = plt.subplots(1, len(laws), figsize=(3.2 * len(laws) + 1.2, 3.2), squeeze=False,
                             layout="constrained")
    grids = []
    for law in laws:
        grid = np.full((len(yl), len(xl)), np.nan)
        for i in range(len(yl)):
            for j in range(len(xl)):
                idx = np.flatnonzero((rows["law"] == law) & (xc == j) & (yc == i))
                grid[i, j] = _pooled(rows, idx, what)[0]
        grids.append(grid)
    finite = np.concatenate([g[np.isfinite(g)] for g in grids]) if grids else np.array([])
    vmin, vmax = (0.0, 1.0) if rate else ((float(finite.min()), float(finite.max())) if finite.size else (0, 1))
    im = None
    for ax, law, grid in zip(axes[0], laws, grids):
        im = ax.imshow(grid, origin="lower", aspect="auto", vmin=vmin, vmax=vmax,
                       cmap="magma_r" if what == "collision_rate" else "viridis")
        ax.set_xticks(range(len(xl)), xl, rotation=45 if len(xl) > 4 else 0, fontsize="small")
        ax.set_yticks(range(len(yl)), yl, fontsize="small")
        ax.set_xlabel(kx)
        ax.set_title(law)
        if len(xl) * len(yl) <= 64:
            for i in range(len(yl)):
                for j in range(len(xl)):
                    if np.isfinite(grid[i, j]):
                        ax.text(j, i, _fmt(float(grid[i, j])), ha="center", va="center", fontsize="x-small",
                                color="white" if (grid[i, j] - vmin) > 0.6 * (vmax - vmin or 1) else "black")
    axes[0][0].set_ylabel(ky)
    fig.colorbar(im, ax=axes[0].tolist(), label=title)
    fig.suptitle(f"{title}, per law (episodes pooled over the other keys)", fontsize="medium")
    return fig


def _curves(plt, rows, laws, k, what, title):
    labels, codes, centres = _levels(rows[k])
    x = centres if centres is not None else np.arange(len(labels))
    fig, ax = plt.subplots(figsize=(5.5, 3.4), layout="constrained")
    for law in laws:
        vals = np.array([_pooled(rows, np.flatnonzero((rows["law"] == law) & (codes == j)), what)
                         for j in range(len(labels))])
        line, = ax.plot(x, vals[:, 0], marker="o", label=law)
        ax.fill_between(x, vals[:, 1], vals[:, 2], alpha=0.2, color=line.get_color())
    if centres is None:
        ax.set_xticks(x, labels)
    ax.set_xlabel(k)
    ax.set_ylabel(title)
    band = "95% Wilson interval" if what.endswith("_rate") else "± 1 std"
    ax.set_title(f"{title} (band: {band})", fontsize="medium")
    ax.legend(fontsize="small", loc="best")
    return fig


def _bars(plt, rows, laws, what, title):
    fig, ax = plt.subplots(figsize=(max(3.5, 1.0 * len(laws) + 1.5), 3.2), layout="constrained")
    vals = np.array([_pooled(rows, np.flatnonzero(rows["law"] == law), what) for law in laws])
    err = np.abs(np.vstack([vals[:, 0] - vals[:, 1], vals[:, 2] - vals[:, 0]]))
    ax.bar(range(len(laws)), vals[:, 0], yerr=err, capsize=3)
    ax.set_xticks(range(len(laws)), laws)
    ax.set_ylabel(title)
    ax.set_title(f"{title} ({'95% Wilson interval' if what.endswith('_rate') else '± 1 std'})", fontsize="medium")
    return fig


def summarize(out, *, figures: bool = True, formats=("png",)) -> tuple[list[dict], str, list[Path]]:
    """Aggregate a sweep's folder: write ``summary.md``, ``summary.csv`` and the plots there.

    Returns
    -------
    (rows, markdown, files)
    """
    from reformation.core.files import atomic_write_bytes
    from reformation.studies.sweep import read_results

    out = Path(out)
    table = read_results(out)
    keys = None
    if (out / "study.toml").is_file():
        from reformation.studies.study import load_study
        from reformation.config.validation import InputError

        try:
            keys = list(load_study(out / "study.toml").keys)
        except InputError:
            keys = None
    keys = design_keys(table, keys)
    rows = summary_rows(table, keys)
    md = markdown_summary(rows, keys)
    atomic_write_bytes(out / "summary.md", md.encode())
    atomic_write_bytes(out / "summary.csv", _csv(rows).encode())
    files = [out / "summary.md", out / "summary.csv"]
    if figures:
        files += summary_figures(table, out, keys, formats=formats)
    return rows, md, files
