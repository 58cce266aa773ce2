"""Compare avoidance laws on a suite of scenarios: one table row per (scenario, law).

Every law runs on every scenario of the suite (:mod:`reformation.studies.suites`). The law is
switched as ``reformation run --law`` does: :func:`reformation.avoidance.switch_law` keeps
the scenario's parameters only for a law of the same family (``paper`` and ``corrected``),
where a shared name means the same thing; any other law starts from its own defaults. The
resolved parameters of each law are reported in the ``law_params`` column. A law may be
given as ``NAME`` or ``NAME:key=value,...`` (as in ``reformation audit``); the
``key=value`` items are set after the switch. ``own_defaults=True`` (``--own-defaults``)
gives every law, the sign family included, only its own defaults.

Per run the metrics of :mod:`reformation.metrics` are reduced to

==========================  ===========================================================
column                      per run
==========================  ===========================================================
collisions                  agent-obstacle contacts (counted at onset)
min_clearance               smallest agent-obstacle distance, m
links_broken                distinct links of A broken after settling
recovery_time               first break to all arcs up for good, s (undefined if none)
final_formation_error       final max_i e_i, m
formation_restored          final error <= restore tolerance and no arc down (0/1)
path_length                 sum over agents of the distance travelled, m
intervention_effort         sum over agents of the integral of |u_obs|, m
==========================  ===========================================================

and aggregated over the seeds of each (scenario, law) into ``<metric>_mean`` and
``<metric>_std``; the standard deviation is the population one (``numpy.std``,
``ddof=0``), so a single seed gives 0. ``recovery_time`` is averaged over the seeds
where it is defined, ``recovery_time_count`` says how many; with none, mean and std
are ``None``. ``formation_restored`` is reported as ``formation_restored_share``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from reformation.avoidance import law_names, switch_law
from reformation.config.scenario import Scenario, parse_scenario, scenario_to_dict, with_overrides
from reformation.config.validation import InputError, suggest

__all__ = [
    "METRICS", "default_laws", "check_laws", "law_scenario", "run_metrics", "compare_runs", "aggregate",
    "compare", "markdown_table", "write_table", "comparison_figures",
]

#: The per-run metrics of a comparison, in table order: (key, header, unit).
METRICS = (
    ("collisions", "collisions", ""),
    ("min_clearance", "min clearance", "m"),
    ("links_broken", "links broken", ""),
    ("recovery_time", "recovery time", "s"),
    ("final_formation_error", "final error", "m"),
    ("formation_restored", "restored", "share"),
    ("path_length", "path length", "m"),
    ("intervention_effort", "effort", "m"),
    ("deadlocked_agents", "deadlocked", ""),
    ("wall_collisions", "wall contacts", ""),
)

#: Laws always in the default set, then these if registered, in this order.
_DEFAULT_CORE = ("paper", "corrected")
_DEFAULT_OPTIONAL = ("apf", "orca", "cbf", "none")


def default_laws() -> list[str]:
    """``paper``, ``corrected``, then whichever of ``apf``, ``orca``, ``cbf``, ``none`` are registered."""
    registered = set(law_names())
    return list(_DEFAULT_CORE) + [n for n in _DEFAULT_OPTIONAL if n in registered]


def _split_spec(spec) -> tuple[str, dict]:
    from reformation.studies.audit import parse_law_spec

    return parse_law_spec(spec)


def check_laws(laws: Sequence[str]) -> list[str]:
    """Validate law specs up front: unknown names raise with a suggestion.

    Parameters
    ----------
    laws : sequence of str
        ``NAME`` or ``NAME:key=value,...``.

    Returns
    -------
    list of str
        The specs, unchanged.

    Raises
    ------
    InputError
        ``unknown law 'orcaa'; did you mean 'orca'? (registered: ...)``, or an empty list.
    """
    laws = list(laws)
    if not laws:
        raise InputError("laws must name at least one avoidance law; got none")
    names = law_names()
    for spec in laws:
        if not isinstance(spec, str):
            raise InputError(f"laws must be strings NAME or NAME:key=value; got {spec!r}")
        name, _ = _split_spec(spec)
        if name not in names:
            raise InputError(f"unknown law {name!r}{suggest(name, names)} (registered: {', '.join(names)})")
    return laws


def law_scenario(scenario: Scenario, law: str, *, own_defaults: bool = False) -> Scenario:
    """``scenario`` with its avoidance law switched to ``law`` (``NAME`` or ``NAME:key=value,...``).

    Parameters the new law does not accept are dropped (:func:`reformation.avoidance.switch_law`),
    or, with ``own_defaults``, all of the scenario's are; the ``key=value`` items are set
    afterwards. The result is validated again.
    """
    name, params = _split_spec(law)
    raw = scenario_to_dict(scenario)
    table = {"law": name} if own_defaults else switch_law(raw["avoidance"], name)
    raw["avoidance"] = {**table, **params}
    return parse_scenario(raw, source=f"{scenario.name} with law {law!r}")


def run_metrics(scenario: Scenario) -> dict:
    """Simulate ``scenario`` (no trajectory kept) and reduce its metrics to :data:`METRICS`."""
    from reformation.sim import simulate

    m = simulate(scenario, record=False).metrics
    return {
        "collisions": m["collisions"],
        "min_clearance": m["min_clearance"],
        "links_broken": m["links_broken"],
        "recovery_time": m["recovery_time"],
        "final_formation_error": m["final_formation_error"],
        "formation_restored": m["formation_restored"],
        "path_length": float(sum(m["path_length"])),
        "intervention_effort": float(sum(m["intervention_effort"])),
        "deadlocked_agents": m["deadlocked_agents"],
        "wall_collisions": m["wall_collisions"],
    }


def _law_params(scenario: Scenario) -> str:
    """The law's parameters as the run used them (those left to the run resolved from it)."""
    import dataclasses

    from reformation.sim.model import law_context

    law = scenario.avoidance.build().resolve(law_context(scenario))
    return ", ".join(f"{f.name}={getattr(law, f.name)}" for f in dataclasses.fields(law))


def _job(item):
    label, index, law, scenario = item
    return {"scenario": label, "seed_index": index, "law": law, "law_params": _law_params(scenario),
            **run_metrics(scenario)}


def _resolve_suite(suite, seeds, seed, overrides):
    if isinstance(suite, str):
        from reformation.studies.suites import suite_or_scenario

        items = suite_or_scenario(suite, seeds=seeds, seed=seed)
    else:
        items = list(suite)
        for item in items:
            if not (isinstance(item, tuple) and len(item) == 3 and isinstance(item[2], Scenario)):
                raise InputError(f"suite must be a suite name or a list of (label, seed_index, Scenario); got {item!r}")
    if overrides:
        items = [(label, k, with_overrides(s, overrides)) for label, k, s in items]
    return items


def compare_runs(suite, laws: Sequence[str], *, seeds: int = 3, seed: int = 0, overrides: dict | None = None,
                 own_defaults: bool = False, jobs: int = 1, scheduler: str | None = None,
                 progress: bool = False) -> list[dict]:
    """Run every law on every scenario of ``suite``: one dict per run.

    Parameters
    ----------
    suite : str or list of (str, int, Scenario)
        A name of :func:`reformation.studies.suites.suite_names`, a built-in scenario or a
        scenario file (:func:`reformation.studies.suites.scenario_suite`), or the output of
        :func:`reformation.studies.suites.make_suite` (``seeds`` and ``seed`` are then ignored).
    laws : sequence of str
        ``NAME`` or ``NAME:key=value,...``; checked before anything runs.
    seeds, seed : int, optional
        Replicates per scenario label and base seed of the suite.
    overrides : dict, optional
        Dotted keys set on every scenario before the law is switched, e.g.
        ``{"simulation.duration": 20.0}``.
    own_defaults : bool, optional
        Give each law only its own defaults instead of the parameters it shares by name
        with the scenario's law (see the module docstring).
    jobs : int, optional
        Worker processes of a local Dask cluster (:mod:`reformation.studies.engine`, the
        engine of ``reformation sweep``); 1: run in this process.
    scheduler : str, optional
        Address (or scheduler file) of a running Dask cluster to run on instead.
    progress : bool, optional
        A progress bar on stderr.

    Returns
    -------
    list of dict
        Keys ``scenario`` (label), ``seed_index``, ``law``, ``law_params`` and the keys of
        :data:`METRICS`; scenario-major, then law, then seed index.
    """
    laws = check_laws(laws)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InputError(f"jobs must be an integer >= 1; got {jobs!r}")
    items = _resolve_suite(suite, seeds, seed, overrides)
    labels = list(dict.fromkeys(label for label, _, _ in items))
    work = [(label, k, law, law_scenario(s, law, own_defaults=own_defaults))   # validate every combination first
            for label_ in labels for law in laws for label, k, s in items if label == label_]
    from contextlib import nullcontext

    from reformation.studies.engine import cluster, unordered

    if scheduler is not None and jobs != 1:
        raise InputError(f"jobs must be left at 1 with a scheduler (its cluster has its own workers); got {jobs!r}")
    ctx = nullcontext(None) if jobs == 1 and scheduler is None else cluster(None if scheduler else jobs, scheduler)
    results: list = [None] * len(work)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(work), desc="compare", unit="run")
    try:
        with ctx as client:
            for i, row in unordered(_job, work, client):
                results[i] = row
                if bar is not None:
                    bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return results


def _mean_std(values) -> tuple[float | None, float | None]:
    vals = np.asarray([v for v in values if v is not None], float)
    if vals.size == 0:
        return None, None
    return float(vals.mean()), float(vals.std())


def aggregate(runs: Sequence[dict]) -> list[dict]:
    """Aggregate :func:`compare_runs` output over seeds: one row per (scenario, law), in first-seen order.

    Returns
    -------
    list of dict
        ``scenario``, ``law``, ``law_params``, ``runs`` (seeds), and per metric ``<metric>_mean``,
        ``<metric>_std``; ``recovery_time_count``; ``formation_restored_share`` instead of
        mean/std for ``formation_restored``.
    """
    groups: dict[tuple, list] = {}
    for r in runs:
        groups.setdefault((r["scenario"], r["law"]), []).append(r)
    rows = []
    for (label, law), group in groups.items():
        row = {"scenario": label, "law": law, "law_params": group[0]["law_params"], "runs": len(group)}
        for key, _, _ in METRICS:
            values = [g[key] for g in group]
            if key == "formation_restored":
                row["formation_restored_share"] = float(np.mean([bool(v) for v in values]))
                continue
            row[f"{key}_mean"], row[f"{key}_std"] = _mean_std(values)
            if key == "recovery_time":
                row["recovery_time_count"] = sum(v is not None for v in values)
        rows.append(row)
    return rows


def compare(suite, laws: Sequence[str] | None = None, *, seeds: int = 3, seed: int = 0, overrides: dict | None = None,
            own_defaults: bool = False, jobs: int = 1, scheduler: str | None = None,
            progress: bool = False) -> list[dict]:
    """Run ``laws`` (default :func:`default_laws`) on ``suite`` and aggregate over seeds.

    :func:`compare_runs` followed by :func:`aggregate`; see those for the arguments and
    the row keys.

    Examples
    --------
    >>> rows = compare("encounters", ["corrected"], seeds=1, overrides={"simulation.duration": 5.0})
    >>> [(r["scenario"], r["law"], r["runs"]) for r in rows]
    [('head-on', 'corrected', 1), ('crossing', 'corrected', 1), ('overtaking', 'corrected', 1)]
    """
    laws = default_laws() if laws is None else laws
    return aggregate(compare_runs(suite, laws, seeds=seeds, seed=seed, overrides=overrides,
                                  own_defaults=own_defaults, jobs=jobs, scheduler=scheduler, progress=progress))


# --- output ----------------------------------------------------------------------------


def _columns(rows) -> list[str]:
    cols = ["scenario", "law", "runs"]
    for key, _, _ in METRICS:
        if key == "formation_restored":
            cols.append("formation_restored_share")
        else:
            cols += [f"{key}_mean", f"{key}_std"] + (["recovery_time_count"] if key == "recovery_time" else [])
    return cols + ["law_params"]


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, (int, np.integer)):
        return str(x)
    if float(x).is_integer() and abs(x) < 1e6:
        return f"{x:g}"
    return f"{x:.3g}" if abs(x) < 1e-2 or abs(x) >= 1e4 else f"{x:.3f}"


def markdown_table(rows: Sequence[dict]) -> str:
    """The rows as a Markdown table, cells ``mean ± std``."""
    head = ["scenario", "law", "seeds"]
    for key, title, unit in METRICS:
        head.append(f"{title} [{unit}]" if unit and unit != "share" else (f"{title} (share)" if unit else title))
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * 2 + ["---:"] * (len(head) - 2)) + "|"]
    for r in rows:
        cells = [str(r["scenario"]), str(r["law"]), str(r["runs"])]
        for key, _, _ in METRICS:
            if key == "formation_restored":
                cells.append(_fmt(r["formation_restored_share"]))
                continue
            mean, std = r[f"{key}_mean"], r[f"{key}_std"]
            cell = "-" if mean is None else f"{_fmt(mean)} ± {_fmt(std)}"
            if key == "recovery_time":
                cell += f" (n={r['recovery_time_count']})"
            cells.append(cell)
        lines.append("| " + " | ".join(cells) + " |")
    params = list(dict.fromkeys((r["law"], r.get("law_params", "")) for r in rows))
    if params:
        lines.append("")
        lines += [f"- `{law}`: {p or 'no parameters'}" for law, p in params]
    return "\n".join(lines) + "\n"


def write_table(rows: Sequence[dict], out_dir) -> tuple[Path, Path]:
    """Write ``comparison.md`` and ``comparison.csv`` to ``out_dir``, each atomically.

    The CSV has one column per key of :func:`aggregate` (``None`` as an empty cell; floats
    written with ``repr``, so they read back exactly).

    Returns
    -------
    (Path, Path)
        The Markdown and the CSV file.
    """
    from reformation.outputs.save import atomic_write_bytes

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cols = _columns(rows)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({c: ("" if r.get(c) is None else r.get(c)) for c in cols})
    md, csv_path = out / "comparison.md", out / "comparison.csv"
    atomic_write_bytes(md, markdown_table(rows).encode())
    atomic_write_bytes(csv_path, buf.getvalue().encode())
    return md, csv_path


def comparison_figures(rows: Sequence[dict], out_dir) -> list[Path]:
    """One bar chart per metric, ``comparison_<metric>.png``: scenarios on the x axis, one bar
    per law, error bars one standard deviation (none for the restored share).

    Returns
    -------
    list of Path
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from reformation.outputs.save import atomic_write_bytes

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    labels = list(dict.fromkeys(r["scenario"] for r in rows))
    laws = list(dict.fromkeys(r["law"] for r in rows))
    index = {(r["scenario"], r["law"]): r for r in rows}
    width = 0.8 / max(len(laws), 1)
    x = np.arange(len(labels))
    written = []
    for key, title, unit in METRICS:
        fig, ax = plt.subplots(figsize=(max(4.0, 1.2 * len(labels) * max(1, len(laws)) / 2) + 1.5, 3.2),
                               layout="constrained")
        for j, law in enumerate(laws):
            means, errs = [], []
            for label in labels:
                r = index.get((label, law))
                if r is None:
                    means.append(math.nan)
                    errs.append(0.0)
                elif key == "formation_restored":
                    means.append(r["formation_restored_share"])
                    errs.append(0.0)
                else:
                    m, s = r[f"{key}_mean"], r[f"{key}_std"]
                    means.append(math.nan if m is None else m)
                    errs.append(0.0 if s is None else s)
            xs = x + (j - (len(laws) - 1) / 2) * width
            ax.bar(xs, means, width, yerr=errs, capsize=2, label=law)
            if key == "recovery_time":             # no bar: say why (nothing broke, or it never recovered)
                for xi, label in zip(xs, labels):
                    r = index.get((label, law))
                    if r is not None and r["recovery_time_mean"] is None:
                        why = "never broke" if not r["links_broken_mean"] else "never recovered"
                        ax.text(xi, 0, why, rotation=90, ha="center", va="bottom", fontsize="x-small", color="0.3")
        ax.set_xticks(x, labels, rotation=20 if len(labels) > 3 else 0)
        ax.set_ylabel(f"{title} [{unit}]" if unit else title)
        ax.set_title(f"{title}: mean ± std over seeds")
        fig.legend(fontsize="small", loc="outside right upper")   # beside the bars, never over them
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=120)
        plt.close(fig)
        path = out / f"comparison_{key}.png"
        atomic_write_bytes(path, buf.getvalue())
        written.append(path)
    return written
