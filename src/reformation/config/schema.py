"""The scenario reference, generated from the schema itself.

Every key of a scenario file is a field of a dataclass of :mod:`reformation.config.scenario`
(or, in ``[avoidance]``, of the law's dataclass, :data:`reformation.config.registry.LAWS`),
and each field carries its rule (what it accepts) and its documentation in its metadata:
``doc``, and where they apply ``unit`` and ``eq`` (the paper's equation). This module reads
them, so the reference cannot drift from the code:

* :func:`schema_rows` gives one ``dict`` per key: ``table``, ``law`` (``None`` outside
  ``[avoidance]``), ``key``, ``path``, ``type``, ``default``, ``unit``, ``constraint``,
  ``eq``, ``applies`` (the motions a field belongs to; ``""``: every motion) and ``doc``;
* :func:`schema_text` prints them for a terminal (``reformation schema [TABLE]``);
* :func:`schema_markdown` writes ``docs/scenario.md``:
  ``python -m reformation.config.schema > docs/scenario.md``.

A law's parameters are documented in its class docstring (the numpydoc ``Parameters``
section); a field's ``unit`` and ``eq`` metadata, where given, win over what the text says
(a unit written as ``..., m`` or an equation as ``eq. (4)``).

Examples
--------
>>> [r["key"] for r in schema_rows("metrics")][:2]
['settle_tolerance', 'restore_tolerance']
>>> (r := schema_rows("formation")[0])["key"], r["default"], r["unit"], r["eq"], r["constraint"]
('gain', '1.0', '1/s', '(2)', '> 0')
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import sys

from reformation.config import scenario as sc
from reformation.config.registry import LAWS, law_class
from reformation.config.validation import InputError, describe, suggest

__all__ = ["TABLES", "schema_rows", "schema_text", "schema_markdown"]

#: The tables of a scenario file, in the order a file lists them; ``scenario``: the top-level keys.
TABLES = ["scenario", "simulation", "agents", "formation", "leader", "sensing", "avoidance", "topology",
          "metrics", "faults", "obstacles", "walls", "failures", "intruders"]

_CLASSES = {"simulation": sc.SimulationConfig, "agents": sc.AgentsConfig, "formation": sc.FormationConfig,
            "leader": sc.LeaderConfig, "sensing": sc.SensingConfig, "topology": sc.TopologyConfig,
            "metrics": sc.MetricsConfig, "faults": sc.FaultsConfig, "obstacles": sc.ObstacleConfig,
            "walls": sc.WallConfig, "failures": sc.FailureConfig, "intruders": sc.IntruderConfig}
_ARRAYS_OF_TABLES = ("obstacles", "walls", "failures", "intruders")

_INTRO = {
    "scenario": "The top-level keys.",
    "simulation": "Time step, duration, seed and what is recorded.",
    "agents": "The agents: where they start, their formation slots, the leader and the robot model.",
    "formation": "The formation graph A and the consensus law, eq. (2).",
    "leader": ("The leader's reference motion, eq. (10): the paper does not give one. With several leaders "
               "(agents.leader a list), one [[leader]] table per leader, in the same order (Several formations, "
               "above)."),
    "sensing": "Obstacle detection and the velocity estimate, eq. (3).",
    "avoidance": "The avoidance law, by name, and its parameters, eqs. (4)-(8) for the paper's law.",
    "topology": "Links of A that break out of range and recover, eq. (11).",
    "metrics": "Tolerances of the reported metrics.",
    "faults": "Communication and sensor faults, drawn from simulation.seed.",
    "obstacles": "Moving obstacles, one [[obstacles]] table each. A key of another motion is refused.",
    "walls": ("Static walls, one [[walls]] table each: polylines (open, or a closed ring) and solid polygons "
              "(convex or not) with a thickness (docs/walls.md). Every law perceives the nearest point of each wall "
              "within sensing.detection_radius, with zero velocity, at every step."),
    "failures": "Agents that fail during the run, one [[failures]] table each.",
    "intruders": ("Agents outside A that broadcast a forged formation reference, one [[intruders]] table each; "
                  "the keys of [[obstacles]] plus forged_offset."),
}

_UNIT = re.compile(r"(?:^|[,;]\s+)(m/s\^2|m\^\d/s|rad/s|m/s|1/s|rad|m|s)(?=$|[\s,.;:)])")
_EQ = re.compile(r"\beqs?\.\s*\((\d+)\)(?:\s*[-\u2013]\s*\((\d+)\))?|\b(Algorithm \d+|Lemma \d+)")
_TYPES = {"float": "float", "int": "integer", "bool": "boolean", "str": "string", "tuple": "[x, y]"}


# --- rows ------------------------------------------------------------------------------------


def schema_rows(table: str | None = None) -> list[dict]:
    """One ``dict`` per key of ``table`` (every table when ``None``), in file order.

    ``table`` is a name of :data:`TABLES`, or ``avoidance.NAME`` for the parameters of one
    law. Every value is a string (``""`` where nothing applies).

    Raises
    ------
    InputError
        For an unknown table, naming the nearest one.
    """
    laws = LAWS.names()
    if table is None:
        return [row for name in TABLES for row in _rows(name, laws)]
    if table in TABLES:
        return _rows(table, laws)
    law = table.partition(".")[2] if table.startswith("avoidance.") else ""
    if law in laws:
        return [row for row in _rows("avoidance", laws) if row["law"] == law]
    choices = TABLES + [f"avoidance.{name}" for name in laws]
    raise InputError(f"unknown table {table!r}{suggest(table, choices)} (tables: {', '.join(TABLES)}; "
                     f"avoidance.LAW for one law: {', '.join(laws)})")


def _rows(table: str, laws: list[str]) -> list[dict]:
    if table == "scenario":
        return [
            _row("scenario", None, "name", "string", "the file's stem (hex7.toml: hex7); unnamed when built in Python",
                 "any string", "", "", "", "the scenario's name: results go to results/NAME"),
            _row("scenario", None, "description", "string", '""', "any string", "", "", "",
                 "one line, listed by reformation scenarios"),
        ]
    if table == "avoidance":
        names = ", ".join(laws)
        rows = [_row("avoidance", None, "law", "string", '"paper"', f"one of {names}", "", "", "",
                     "the avoidance law, a name of reformation.config.registry.LAWS; the other keys of "
                     "[avoidance] are its parameters (below); switching it (--law, or an avoidance.law "
                     "override) keeps only the parameters of the same family")]
        for law in laws:
            rows += _law_rows(law)
        return rows
    cls = _CLASSES[table]
    rows = [_field_row(table, None, f, f.metadata.get("doc", "")) for f in dataclasses.fields(cls)]
    if table == "formation":            # read when the file is loaded, replaced by the arcs it holds
        rows.append(_row("formation", None, "graph", "string", "none", "a graph file: .edges/.el/.edgelist, .adjlist, "
                         ".graphml, .gml, or a 0/1 matrix (.txt, .csv)", "", "(2), (11)", "",
                         "instead of adjacency or arcs: a graph file, relative to the scenario file ('u v' per "
                         "line of an edge list: u sends to v, numbered from 1; docs/topology.md, Graph files); "
                         "the resolved scenario holds its arcs"))
    return rows


def _row(table, law, key, type_, default, constraint, unit, eq, applies, doc) -> dict:
    path = key if table == "scenario" else f"{table}.{key}"
    return {"table": table, "law": law, "key": key, "path": path, "type": type_, "default": default,
            "unit": unit, "constraint": constraint, "eq": eq, "applies": applies, "doc": doc}


def _field_row(table: str, law: str | None, f: dataclasses.Field, doc: str, doc_type: str = "") -> dict:
    meta = f.metadata
    rule = meta.get("rule")
    kind, constraint = describe(rule) if rule is not None else ("", "")
    registry = getattr(rule, "registry", None)
    if registry is not None:
        constraint = f"one of {', '.join(registry.names())}"
    constraint = meta.get("constraint", constraint)
    kind = kind or doc_type or _TYPES.get(str(f.type).replace(" | None", ""), str(f.type))
    unit = meta["unit"] if "unit" in meta else _unit_of(doc)
    eq = meta["eq"] if "eq" in meta else _eq_of(doc)
    motions = meta.get("motions")
    applies = ", ".join(motions) if motions else ""
    doc = " ".join(doc.replace("``", "`").split())
    if unit and doc.endswith(f", {unit}"):
        doc = doc[: -len(unit) - 2]                # the unit has its own column
    return _row(table, law, f.name, kind, _default(table, f), constraint or "-", unit, eq, applies,
                doc or "(undocumented)")


def _default(table: str, f: dataclasses.Field) -> str:
    meta = f.metadata
    if "default_text" in meta:
        return meta["default_text"]
    motions, needed = meta.get("motions"), meta.get("required_for", ())
    if motions and set(motions) <= set(needed):
        return "required"
    if f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        value = f.default
    if value is None and table == "agents" and sc.DYNAMICS_FIELD_DEFAULTS.get(f.name) is not None:
        value = sc.DYNAMICS_FIELD_DEFAULTS[f.name]          # resolved when neither file nor preset gives it
    return _toml(value)


def _toml(value) -> str:
    if value is None:
        return "absent"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def _unit_of(doc: str) -> str:
    m = _UNIT.search(doc)
    return m.group(1) if m else ""


def _eq_of(doc: str) -> str:
    found = []
    for m in _EQ.finditer(doc):
        if m.group(3):
            found.append(m.group(3))
        else:
            found.append(f"({m.group(1)})" + (f"-({m.group(2)})" if m.group(2) else ""))
    return ", ".join(dict.fromkeys(found))


# --- laws ------------------------------------------------------------------------------------


def _law_rows(law: str) -> list[dict]:
    cls = law_class(law)
    params = _numpydoc_parameters(inspect.getdoc(cls) or "")
    rows = []
    for f in dataclasses.fields(cls):
        doc_type, doc = params.get(f.name, ("", f.metadata.get("doc", "")))
        rows.append(_field_row("avoidance", law, f, f.metadata.get("doc", doc), _law_type(doc_type)))
    return rows


def _law_type(doc_type: str) -> str:
    doc_type = doc_type.replace(" or None", "")
    return _TYPES.get(doc_type, "string" if doc_type.startswith("{") else doc_type)


def _numpydoc_parameters(doc: str) -> dict[str, tuple[str, str]]:
    """``{name: (type, description)}`` from the ``Parameters`` section of a numpydoc docstring."""
    lines = doc.splitlines()
    out: dict[str, tuple[str, list[str]]] = {}
    inside, current = False, None
    for k, line in enumerate(lines):
        underline = k + 1 < len(lines) and set(lines[k + 1].strip()) == {"-"} and line.strip()
        if underline:
            inside, current = line.strip() == "Parameters", None
            continue
        if not inside or set(line.strip()) == {"-"}:
            continue
        if line and not line[0].isspace():
            name, _, type_ = line.partition(":")
            current = name.strip()
            out[current] = (type_.strip(), [])
        elif current is not None and line.strip():
            out[current][1].append(line.strip())
    return {name: (type_, " ".join(text)) for name, (type_, text) in out.items()}


def _law_summary(law: str) -> str:
    """The first paragraph of the law's docstring (up to a blank line or a section)."""
    lines = (inspect.getdoc(law_class(law)) or "").splitlines() + [""]
    first = []
    for line, after in zip(lines, lines[1:]):
        if not line.strip() or (after.strip() and set(after.strip()) == {"-"}):
            break
        first.append(line.strip())
    return " ".join(first).replace("``", "`")


# --- output ----------------------------------------------------------------------------------


def _heading(table: str) -> str:
    if table == "scenario":
        return "top level"
    return f"[[{table}]]" if table in _ARRAYS_OF_TABLES else f"[{table}]"


def _groups(table: str | None):
    """``(title, intro, rows)`` per table of ``table`` (every table when ``None``), and per
    law within ``[avoidance]`` (a law without parameters too)."""
    rows = schema_rows(table)
    order: dict[tuple, list] = {}
    for r in rows:
        order.setdefault((r["table"], r["law"]), []).append(r)
    if table is not None and table.startswith("avoidance."):
        order.setdefault(("avoidance", table.partition(".")[2]), [])
    elif table in (None, "avoidance"):
        for law in LAWS.names():
            order.setdefault(("avoidance", law), [])
        order = dict(sorted(order.items(), key=lambda kv: (TABLES.index(kv[0][0]), kv[0][1] or "")))
    for (name, law), group in order.items():
        if law is None:
            yield _heading(name), _INTRO[name], group
        else:
            yield f'[avoidance] law = "{law}"', _law_summary(law) + ("" if group else " No parameters."), group


def schema_text(table: str | None = None) -> str:
    """The reference of ``table`` (every table when ``None``) for a terminal: per key, its
    path, then type, default, unit, equation and the motions it belongs to, the constraint,
    and what it means."""
    out = []
    for title, intro, rows in _groups(table):
        out.append(f"{title}  {intro}")
        for r in rows:
            facts = [f"type {r['type']}", f"default {r['default']}"]
            facts += [f"unit {r['unit']}"] * bool(r["unit"]) + [f"paper: {r['eq']}"] * bool(r["eq"])
            facts += [f"motion {r['applies']}"] * bool(r["applies"])
            out.append(f"  {r['path']}")
            out.append(f"      {'; '.join(facts)}")
            out.append(f"      must be: {r['constraint']}")
            out.append(f"      {r['doc']}")
        out.append("")
    return "\n".join(out)


_HEADER = """\
<!-- Generated from the schema (src/reformation/config/scenario.py and the laws' docstrings): do not edit.
     Regenerate with: python -m reformation.config.schema > docs/scenario.md -->

# Scenario reference

A scenario is a TOML file with the tables below (the built-in ones are in
`src/reformation/config/scenarios/`; `reformation scenarios` lists them). Every table and
every key may be left out except `agents.positions`, `agents.offsets` and the formation
graph (`formation.adjacency` or `formation.arcs`); what is left out takes its default. An unknown key is refused, naming the nearest valid
one; a bad value is refused naming the field, the constraint and the value. Agents are
numbered from 1, and `a_ij = 1` when agent j sends to agent i, as in the paper. Equation
numbers are the paper's (Wang, Li, Yu, He, Guan; see [paper.md](paper.md)).

The same reference on the command line: `reformation schema [TABLE]`, e.g.
`reformation schema obstacles` or `reformation schema avoidance.orca`.

**Motions.** `[leader]`, `[[obstacles]]` and `[[intruders]]` move by a `motion`, and each
motion has its own keys (column *motion*; empty: every motion). A key of another motion
is refused (`radius` on a `linear` obstacle), and a motion's defining key must be given
(`velocity` for `linear`, `radius` for `circular`, `waypoints` and `speed` for
`waypoints`, `patrol` and `loop`, `velocities` and `durations` for `profile`, `speed` for
`random_walk`). `static` and `stationary` are the same motion in both places; the resolved
file writes `static` for obstacles and `stationary` for the leader. Obstacles that
`bounce` reflect off the `[[walls]]` (docs/walls.md).

**Several formations.** `agents.leader` may list several leaders, `leader = [1, 6]`, each
with its own reference motion: one `[[leader]]` table per leader, in the same order (the
keys of `[leader]`). The formation graph A then has one component per leader, the agents it
reaches along arcs of A: every agent must be reached by exactly one leader (a follower
reached by none, or by two leaders, or a leader reached by another, is refused naming the
agent), so no arc joins two formations and eq. (2) runs in each on its own, with the offsets
of a formation relative to its own leader. The formation error of an agent is measured from
its own leader; the metrics add, per formation `k`, `settle_time_formation_k`,
`formation_restored_formation_k`, `max_simultaneous_outage_formation_k` and the others of
docs/metrics.md; Theorem 2 is reported per leader's component (`reformation topology`, the
run's analysis). Agents of another formation are, to every law but ORCA, moving obstacles:
sensed as obstacles are (eq. (3) samples within `sensing.detection_radius`, or in oracle
mode the true position and the velocity of the last step); ORCA avoids every agent already,
reciprocally. The compiled engine runs one leader: several formations run on the NumPy
engine (`engine_note`). Built-in example: `two-formations` (docs/walls.md). A list of one
leader is that leader.

**Overrides.** `reformation run SCENARIO --set KEY=VALUE` (and `load_scenario(...,
overrides)`) sets a dotted key; the value is read as TOML, a bare word as a string. An item
of an array of tables is indexed from 0, as `obstacles.0.velocity` or
`obstacles[0].velocity` (the `[[leader]]` tables of several formations as `leader.1.speed`), e.g. `--set 'obstacles[0].motion=waypoints' --set
'obstacles[0].waypoints=[[1.0, 1.0]]' --set obstacles[0].speed=0.2`. Switching the law
(`--law`, `avoidance.law`) keeps the parameters of the same family only; switching a
motion likewise drops the keys of the old motion that the new one does not have.

**The resolved file.** Each run writes `scenario.toml`: every key with its value, the
keys of other motions left out.
"""


def _cell(text: str) -> str:
    return text.replace("|", "\\|") if text else ""


def schema_markdown() -> str:
    """The whole reference as Markdown: ``docs/scenario.md``."""
    out = [_HEADER]
    for title, intro, rows in _groups(None):
        out.append(f"## `{title}`" if title != "top level" else "## Top level")
        out.append("")
        out.append(intro)
        out.append("")
        if not rows:
            continue
        motion = any(r["applies"] for r in rows)
        head = ["key", "type", "default", "unit", "constraint", "eq."] + ["motion"] * motion + ["meaning"]
        out.append("| " + " | ".join(head) + " |")
        out.append("|" + "---|" * len(head))
        for r in rows:
            cells = [f"`{r['key']}`", _cell(r["type"]), f"`{_cell(r['default'])}`" if r["default"] not in
                     ("required", "absent") and not r["default"].startswith("the ") else _cell(r["default"]),
                     _cell(r["unit"]), _cell(r["constraint"]), _cell(r["eq"])]
            cells += [_cell(r["applies"])] * motion + [_cell(r["doc"])]
            out.append("| " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


if __name__ == "__main__":
    sys.stdout.write(schema_markdown())
