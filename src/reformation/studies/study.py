"""Study files: a scenario, laws and a design over dotted scenario keys, resolved into cells.

A study is read from a TOML file (:func:`load_study`) or a mapping (:func:`parse_study`)::

    [study]
    scenario = "paper-linear"        # a built-in name, or a scenario file (relative to the study file)
    laws = ["paper", "corrected"]    # optional; default: the scenario's own law. NAME or NAME:key=value,...
    episodes = 20                    # randomised episodes per cell, run as one batch
    seed = 0                         # the episodes' streams (and the sample design's)
    [study.randomization]            # the fields of reformation.Randomization
    position_std = 0.2
    [study.grid]                     # full factorial over dotted scenario keys
    "avoidance.gain" = [0.3, 0.5, 0.8]
    "topology.comm_range" = [2.9, 3.0]
    [study.sample]                   # and/or a random design of n points
    n = 16
    method = "lhs"                   # "lhs" (Latin hypercube, scipy.stats.qmc) or "random"
    "obstacles[0].velocity" = {choices = [[-0.1, -0.1], [-0.2, -0.1]]}
    "sensing.noise_std" = {range = [0.0, 0.02]}

The **cells** are every grid combination, times every sample point (when both are given),
times every law, in that order (the law varies fastest): cell ``k`` is the ``k``-th of
them. Each cell is one batch of ``episodes`` episodes of the scenario with the cell's
values set, run by :func:`reformation.simulate_episodes` with the study's seed and
randomization. Every cell uses the same episode streams (episode ``b`` of every cell draws
the same perturbations and runtime noise): cells differ by their values, not by their draws
(common random numbers), so a difference between two cells is not sampling noise of the
perturbations.

The law of a cell is switched first (as ``reformation compare`` does, keeping the
parameters it shares with the scenario's law), then the cell's values are set; so a grid
over ``avoidance.gain`` sets the gain of every law, and a law without that parameter is
refused when the study is read, as every cell is built and validated before anything runs.
"""

from __future__ import annotations

import hashlib
from importlib import resources
import itertools
import json
import math
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reformation.config.scenario import Scenario, load_scenario, scenario_to_dict, with_overrides
from reformation.config.validation import InputError, suggest

__all__ = ["Study", "Cell", "load_study", "parse_study", "study_toml", "run_cell", "cell_columns", "metric_arrays",
           "SAMPLE_METHODS", "AGENT_SUMS"]

#: Random designs of ``[study.sample]``.
SAMPLE_METHODS = ("lhs", "random")
#: Per-agent metrics reported per episode as their sum over the agents (column named as the metric).
AGENT_SUMS = ("path_length", "intervention_effort")

_STUDY_KEYS = ("scenario", "description", "laws", "episodes", "seed", "randomization", "grid", "encounter", "sample")
_SAMPLE_OPTIONS = ("n", "method")
#: Keys a design may not set: what the study itself sets.
_RESERVED = {
    "avoidance.law": "the law of a cell is set by study.laws",
    "simulation.seed": "episodes draw from study.seed, not simulation.seed",
    "name": "a study runs one scenario",
}
#: The columns every row has before its design keys.
ID_COLUMNS = ("cell", "law", "episode")


@dataclass(frozen=True)
class Cell:
    """One batch of episodes: its index, law spec and design values (``{key: value}``)."""

    index: int
    law: str
    values: dict


@dataclass(frozen=True, eq=False)
class Study:
    """A resolved study: the base scenario, laws, design and the cells they make.

    ``fingerprint`` hashes everything that decides the rows (the resolved scenario, the
    laws, episodes, seed, randomization and every cell's values), so two studies with the
    same fingerprint give the same dataset.
    """

    scenario: Scenario
    source: str
    laws: tuple[str, ...]
    episodes: int
    seed: int
    randomization: object
    grid: dict
    sample: dict | None
    keys: tuple[str, ...]
    cells: tuple[Cell, ...]
    cell_scenarios: tuple[Scenario, ...] = field(repr=False)
    encounter: dict | None = None      # [study.encounter]: options and axes (reformation.studies.encounter)
    description: str = ""
    fingerprint: str = ""
    column_types: dict = field(default_factory=dict, repr=False)   # the Arrow type of each design key

    def __len__(self) -> int:
        return len(self.cells)

    def task(self, cell: Cell) -> tuple:
        """What a worker needs to run ``cell`` (picklable): see :func:`run_cell`."""
        return (self.cell_scenarios[cell.index], self.episodes, self.seed, self.randomization)


def _fail(field_: str, constraint: str, value) -> InputError:
    return InputError(f"{field_} must be {constraint}; got {value!r}")


def _int(field_: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise _fail(field_, f"an integer >= {low}", value)
    return value


def _design_key(where: str, key) -> str:
    if not isinstance(key, str) or "." not in key.replace("[", "."):
        raise InputError(f"{where} keys must be dotted scenario keys like 'avoidance.gain' or "
                         f"'obstacles[0].velocity'; got {key!r}")
    if key in _RESERVED:
        raise InputError(f"{where} must not set {key!r}: {_RESERVED[key]}")
    return key


def _values(where: str, values) -> tuple:
    if not isinstance(values, list) or not values:
        raise _fail(where, "a non-empty list of values", values)
    seen = []
    for v in values:
        if v in seen:
            raise InputError(f"{where} must not repeat a value; got {v!r} twice")
        seen.append(v)
    return tuple(values)


def _parse_sample(table, seed: int) -> tuple[dict, list[dict]]:
    """The sample table (resolved: n, method, keys) and its points."""
    from scipy.stats import qmc

    if not isinstance(table, dict):
        raise _fail("study.sample", "a table", table)
    n = _int("study.sample.n", table.get("n"), 1) if "n" in table else None
    if n is None:
        raise InputError("study.sample.n must be given: the number of points (an integer >= 1)")
    method = table.get("method", "lhs")
    if method not in SAMPLE_METHODS:
        raise InputError(f"study.sample.method must be one of {', '.join(SAMPLE_METHODS)}; got {method!r}"
                         f"{suggest(str(method), SAMPLE_METHODS)}")
    specs = {}
    for key, spec in table.items():
        if key in _SAMPLE_OPTIONS:
            continue
        where = f"study.sample.{key!r}" if "." in str(key) else f"study.sample.{key}"
        if "." not in str(key).replace("[", "."):
            raise InputError(f"unknown key 'study.sample.{key}'{suggest(str(key), _SAMPLE_OPTIONS)} (valid: n, method, "
                             "and dotted scenario keys)")
        _design_key("study.sample", key)
        if not isinstance(spec, dict) or len(spec) != 1 or not ({"range", "choices"} & set(spec)):
            raise _fail(where, "{range = [low, high]} or {choices = [...]}", spec)
        if "range" in spec:
            r = spec["range"]
            ok = (isinstance(r, list) and len(r) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                              and math.isfinite(x) for x in r) and r[0] < r[1])
            if not ok:
                raise _fail(f"{where}.range", "[low, high] with finite low < high", r)
            specs[key] = {"range": [float(r[0]), float(r[1])]}
        else:
            specs[key] = {"choices": list(_values(f"{where}.choices", spec["choices"]))}
    if not specs:
        raise InputError("study.sample must name at least one dotted scenario key to sample")
    d = len(specs)
    rng = np.random.default_rng([seed, 0, 0x5A3D])        # its own stream, apart from the episodes' [seed, b]
    if method == "lhs":
        u = qmc.LatinHypercube(d, rng=rng).random(n)
    else:
        u = rng.random((n, d))
    points = []
    for row in u:
        point = {}
        for (key, spec), x in zip(specs.items(), row):
            if "range" in spec:
                lo, hi = spec["range"]
                point[key] = float(lo + (hi - lo) * x)
            else:
                choices = spec["choices"]
                point[key] = choices[min(int(x * len(choices)), len(choices) - 1)]
        points.append(point)
    return {"n": n, "method": method, **specs}, points


def _scenario_source(value, base: Path | None) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _fail("study.scenario", "a built-in scenario name or a path to a scenario file", value)
    looks_like_path = value.endswith(".toml") or "/" in value or "\\" in value
    if looks_like_path and base is not None and not Path(value).is_absolute():
        return str(base / value)
    return value


def parse_study(raw: dict, *, base: str | Path | None = None, source: str = "study") -> Study:
    """Resolve a study mapping (the ``[study]`` table, or a mapping holding it).

    ``base`` is the folder a relative scenario path is read from (the study file's).
    Every cell's scenario is built and validated here; any bad value raises
    :class:`~reformation.config.validation.InputError` with one line naming it.
    """
    from reformation.studies.compare import check_laws, law_scenario
    from reformation.studies.encounter import RELATIVE_SPEED, encounter_overrides, parse_encounter
    from reformation.studies.episodes import Randomization

    if not isinstance(raw, dict):
        raise _fail(source, "a table", raw)
    if set(raw) != {"study"}:
        extra = sorted(set(raw) - {"study"})
        if "study" not in raw:
            raise InputError(f"{source} must have a [study] table; got {', '.join(map(repr, raw)) or 'an empty file'}")
        raise InputError(f"{source} must hold only the [study] table; got also {', '.join(map(repr, extra))}")
    table = raw["study"]
    if not isinstance(table, dict):
        raise _fail("study", "a table", table)
    for key in table:
        if key not in _STUDY_KEYS:
            raise InputError(f"unknown key 'study.{key}'{suggest(key, _STUDY_KEYS)} (valid: {', '.join(_STUDY_KEYS)})")
    if "scenario" not in table:
        raise InputError("study.scenario must be given: a built-in scenario name or a path to a scenario file")
    src = _scenario_source(table["scenario"], Path(base) if base is not None else None)
    scenario = load_scenario(src)
    laws = table.get("laws")
    if laws is None:
        laws = [scenario.avoidance.law]
    elif not isinstance(laws, list) or not laws:
        raise _fail("study.laws", "a non-empty list of law specs (NAME or NAME:key=value,...)", laws)
    laws = tuple(check_laws(_values("study.laws", laws)))
    episodes = _int("study.episodes", table.get("episodes", 1), 1)
    seed = _int("study.seed", table.get("seed", 0), 0)
    randomization = Randomization.from_table(table.get("randomization", {}))
    grid_table = table.get("grid", {})
    if not isinstance(grid_table, dict):
        raise _fail("study.grid", "a table of dotted scenario keys to lists of values", grid_table)
    grid = {_design_key("study.grid", k): _values(f"study.grid.{k!r}", v) for k, v in grid_table.items()}
    sample, points = (None, [{}])
    if "sample" in table:
        sample, points = _parse_sample(table["sample"], seed)
        both = set(grid) & set(k for k in sample if k not in _SAMPLE_OPTIONS)
        if both:
            raise InputError(f"study.grid and study.sample must set different keys; both set {sorted(both)[0]!r}")
    description = table.get("description", "")
    if not isinstance(description, str):
        raise _fail("study.description", "a string", description)
    options, axes = (None, {})
    if "encounter" in table:
        options, axes = parse_encounter(table["encounter"], scenario)
        both = set(grid) & {"obstacles[%d].%s" % (options["obstacle"] - 1, f)
                            for f in ("position", "velocity", "motion", "start_time")}
        if both:
            raise InputError(f"study.grid must not set {sorted(both)[0]!r}: study.encounter places that obstacle")
    keys = tuple(grid) + tuple(axes) + ((RELATIVE_SPEED,) if axes else ()) + tuple(points[0])
    cells, scenarios = [], []
    combos = list(itertools.product(*grid.values(), *axes.values())) if grid or axes else [()]
    law_bases = {law: law_scenario(scenario, law) for law in laws}
    for combo in combos:
        for point in points:
            values = {**dict(zip((*grid, *axes), combo)), **point}
            overrides = {k: v for k, v in values.items() if k not in axes}
            if axes:
                try:
                    placed = with_overrides(scenario, overrides) if overrides else scenario
                    extra, rel = encounter_overrides(placed, options, values)
                except InputError as exc:
                    raise InputError(f"study cell {len(cells)} ({_describe(values)}): {exc}") from None
                values = {**{k: values[k] for k in (*grid, *axes)}, RELATIVE_SPEED: rel, **point}
                overrides.update(extra)
            for law in laws:
                k = len(cells)
                try:
                    s = with_overrides(law_bases[law], overrides) if overrides else law_bases[law]
                except InputError as exc:
                    raise InputError(f"study cell {k} (law {law!r}, {_describe(values)}): {exc}") from None
                cells.append(Cell(k, law, values))
                scenarios.append(s)
    encounter = None if options is None else {**options, **{k.split(".", 1)[1]: list(v) for k, v in axes.items()}}
    study = Study(scenario=scenario, source=str(table["scenario"]), laws=laws, episodes=episodes, seed=seed,
                  randomization=randomization, grid={k: list(v) for k, v in grid.items()}, sample=sample, keys=keys,
                  cells=tuple(cells), cell_scenarios=tuple(scenarios), encounter=encounter,
                  description=description)
    object.__setattr__(study, "column_types", _column_types(study))   # mixed value types refused here
    object.__setattr__(study, "fingerprint", _fingerprint(study))
    return study


def _describe(values: dict) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in values.items()) or "no design values"


def builtin_studies() -> dict[str, str]:
    """The studies shipped with the package (``reformation studies``): ``{name: description}``."""
    folder = resources.files("reformation.studies") / "builtin"
    out = {}
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            raw = tomllib.loads(entry.read_text(encoding="utf-8"))
            out[entry.name[:-5]] = raw.get("study", {}).get("description", "")
    return out


def load_study(path: str | Path) -> Study:
    """Read and resolve a study file (a relative ``scenario`` path is relative to it), or a
    built-in study by name (:func:`builtin_studies`: ``atlas-encounter``, ...)."""
    if isinstance(path, str) and not path.endswith(".toml") and not Path(path).exists():
        names = builtin_studies()
        if path in names:
            text = (resources.files("reformation.studies") / "builtin" / f"{path}.toml").read_text(encoding="utf-8")
            return parse_study(tomllib.loads(text), source=path)
        raise InputError(f"STUDY must be a study file (.toml) or a built-in study ({', '.join(names)}); "
                         f"got {path!r}{suggest(path, tuple(names))}")
    path = Path(path)
    if path.is_dir():
        raise InputError(f"STUDY must be a study file (.toml); got {str(path)!r}, a directory")
    if not path.is_file():
        raise InputError(f"STUDY must be a study file (.toml); got {str(path)!r}, which does not exist")
    try:
        raw = tomllib.loads(path.read_bytes().decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path} is not valid TOML: {exc}") from None
    return parse_study(raw, base=path.parent, source=str(path))


def _plain(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def _fingerprint(study: Study) -> str:
    import dataclasses

    doc = {"scenario": _plain(scenario_to_dict(study.scenario)), "laws": list(study.laws),
           "episodes": study.episodes, "seed": study.seed,
           "randomization": dataclasses.asdict(study.randomization),
           "cells": [[c.law, _plain(c.values)] for c in study.cells]}
    if study.encounter is not None:
        doc["encounter"] = study.encounter
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def study_toml(study: Study, scenario_file: str = "scenario.toml") -> str:
    """The resolved study as TOML, with ``scenario`` pointing at ``scenario_file`` (the
    resolved scenario written beside it): read back with :func:`load_study`, it gives the
    same cells and fingerprint."""
    import dataclasses

    from reformation.core.files import toml_text

    table = {"scenario": scenario_file, "laws": list(study.laws), "episodes": study.episodes, "seed": study.seed,
             "randomization": dataclasses.asdict(study.randomization)}
    if study.grid:
        table["grid"] = study.grid
    if study.encounter is not None:
        table["encounter"] = study.encounter
    if study.sample is not None:
        table["sample"] = study.sample
    if study.description:
        table["description"] = study.description
    head = (f"# reformation study, resolved from {study.source!r}: {len(study.cells)} cells x {study.episodes} "
            f"episodes\n# fingerprint: {study.fingerprint}\n")
    return head + toml_text({"study": table})


# --- running a cell ----------------------------------------------------------------------------


def run_cell(task: tuple) -> dict:
    """Run one cell's batch (``Study.task(cell)``): ``{column: array (episodes,)}`` of its
    scalar metrics, the per-agent sums of :data:`AGENT_SUMS`, and ``wall_time`` (the batch's
    seconds, the same in every row of the cell). A metric with no value in an episode (no
    obstacle: no clearance; never recovered) is NaN, and marked in ``"__null__"``."""
    from reformation.studies.episodes import simulate_episodes

    scenario, episodes, seed, randomization = task
    t0 = time.perf_counter()
    result = simulate_episodes(scenario, episodes, seed=seed, randomization=randomization)
    table = result.table
    cols = {name: np.asarray(v) for name, v in table.rows.items()}
    for name in AGENT_SUMS:
        if name in table.arrays:
            cols[name] = np.asarray(table.arrays[name], float).sum(axis=1)
    cols["wall_time"] = np.full(episodes, time.perf_counter() - t0)
    cols["__null__"] = sorted(n for n in cols if n in table.nullable)
    return cols


def _column_types(study: Study) -> dict:
    """The Arrow type of each design key's column: bool, int64, float64, string, or a JSON
    string for a list value (a velocity, a point); mixing kinds in one key is refused."""
    import pyarrow as pa

    out = {}
    for key in study.keys:
        vals = [c.values[key] for c in study.cells]
        kinds = {("bool" if isinstance(v, bool) else "int" if isinstance(v, int) else
                  "float" if isinstance(v, float) else "str" if isinstance(v, str) else "json") for v in vals}
        if kinds <= {"bool"}:
            out[key] = pa.bool_()
        elif kinds <= {"int"}:
            out[key] = pa.int64()
        elif kinds <= {"int", "float"}:
            out[key] = pa.float64()
        elif kinds <= {"str"}:
            out[key] = pa.string()
        elif kinds <= {"json"}:
            out[key] = "json"
        else:
            raise InputError(f"study key {key!r} must take values of one kind (numbers, strings, booleans or "
                             f"lists); got {', '.join(sorted(kinds))}")
    return out


def cell_columns(study: Study, cell: Cell, cols: dict):
    """The rows of one cell as a :class:`pyarrow.Table`: ``cell``, ``law``, ``episode``, a
    column per design key, then the metric columns of :func:`run_cell`."""
    import pyarrow as pa

    cols = dict(cols)
    null = set(cols.pop("__null__", ()))
    n = len(cols["wall_time"])
    types = study.column_types
    data = {"cell": pa.array(np.full(n, cell.index, np.int64)), "law": pa.array([cell.law] * n, pa.string()),
            "episode": pa.array(np.arange(n, dtype=np.int64))}
    for key in study.keys:
        v = cell.values[key]
        t = types[key]
        data[key] = (pa.array([json.dumps(_plain(v))] * n, pa.string()) if t == "json" else pa.array([v] * n, t))
    data.update(metric_arrays(cols, null))
    return pa.table(data)


def metric_arrays(cols: dict, null=None) -> dict:
    """The metric columns of :func:`run_cell` as Arrow arrays: NaN in a column of ``null``
    (default ``cols["__null__"]``) is a null."""
    import pyarrow as pa

    null = set(cols.get("__null__", ()) if null is None else null)
    out = {}
    for name, v in cols.items():
        if name == "__null__":
            continue
        v = np.asarray(v)
        out[name] = pa.array(v, mask=np.isnan(v)) if name in null and v.dtype.kind == "f" else pa.array(v)
    return out
