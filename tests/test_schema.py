"""The scenario reference, generated from the schema itself (issue 14, item 4).

Every key of every table and every parameter of every registered law is documented (a
field added without a ``doc`` fails here); ``docs/scenario.md`` is the generator's output
(so the reference cannot drift from the code); ``reformation schema [TABLE]`` prints it.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from reformation.config import scenario as sc
from reformation.config.registry import LAWS, law_class
from reformation.config.schema import TABLES, schema_markdown, schema_rows, schema_text
from reformation.config.validation import InputError

ROOT = Path(__file__).resolve().parents[1]

SECTIONS = {"simulation": sc.SimulationConfig, "agents": sc.AgentsConfig, "formation": sc.FormationConfig,
            "leader": sc.LeaderConfig, "sensing": sc.SensingConfig, "topology": sc.TopologyConfig,
            "metrics": sc.MetricsConfig, "faults": sc.FaultsConfig, "obstacles": sc.ObstacleConfig,
            "failures": sc.FailureConfig, "intruders": sc.IntruderConfig, "walls": sc.WallConfig}


def test_every_table_is_listed():
    assert TABLES == ["scenario", "simulation", "agents", "formation", "leader", "sensing", "avoidance",
                      "topology", "metrics", "faults", "obstacles", "walls", "failures", "intruders"]


def test_every_field_of_every_table_has_a_row_with_documentation():
    rows = schema_rows()
    got = {(r["table"], r["law"], r["key"]) for r in rows}
    want = {("scenario", None, "name"), ("scenario", None, "description"), ("avoidance", None, "law"),
            ("formation", None, "graph")}          # read when loading, replaced by its arcs
    want |= {(t, None, f.name) for t, cls in SECTIONS.items() for f in dataclasses.fields(cls)}
    want |= {("avoidance", law, f.name) for law in LAWS.names() for f in dataclasses.fields(law_class(law))}
    assert got == want
    for r in rows:
        where = f"{r['table']}{'.' + r['law'] if r['law'] else ''}.{r['key']}"
        for column in ("type", "default", "constraint", "doc"):
            assert r[column], f"{where} has no {column}"
        assert not r["doc"].startswith("(undocumented"), where


def test_every_config_field_carries_its_doc_in_its_metadata():
    for table, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            assert f.metadata.get("doc"), f"{table}.{f.name}"


@pytest.mark.parametrize("table, key, unit, eq", [
    ("simulation", "dt", "s", "(1)"),
    ("formation", "gain", "1/s", "(2)"),
    ("sensing", "detection_radius", "m", "(3), Algorithm 1"),
    ("sensing", "sampling_period", "s", "(3)"),
    ("topology", "comm_range", "m", "(11)"),
    ("leader", "velocity", "m/s", "(10)"),
    ("obstacles", "angular_velocity", "rad/s", ""),
    ("agents", "max_acceleration", "m/s^2", ""),
])
def test_units_and_equations(table, key, unit, eq):
    (row,) = [r for r in schema_rows(table) if r["key"] == key]
    assert (row["unit"], row["eq"]) == (unit, eq)


def test_law_parameters_come_from_the_law_s_docstring():
    rows = {r["key"]: r for r in schema_rows("avoidance.paper")}
    assert set(rows) == {"gain", "protection_radius", "min_axis_distance", "approach_gate", "cross_sign"}
    assert rows["gain"]["eq"].startswith("(4)") and rows["gain"]["constraint"] == "> 0"
    assert rows["cross_sign"]["constraint"] == "one of avoiding, textbook"
    orca = {r["key"]: r for r in schema_rows("avoidance.orca")}
    assert orca["time_horizon"]["unit"] == "s" and orca["radius"]["default"] == "absent"


def test_motions_say_which_fields_are_theirs():
    rows = {r["key"]: r for r in schema_rows("obstacles")}
    assert "waypoints" in rows["motion"]["doc"] and "stationary" in rows["motion"]["constraint"]
    assert rows["radius"]["applies"] == "circular" and rows["velocity"]["applies"] == "linear"
    assert rows["collision_radius"]["applies"] == ""


def test_the_reference_is_the_generator_s_output():
    doc = (ROOT / "docs" / "scenario.md").read_text()
    assert doc == schema_markdown(), ("docs/scenario.md is out of date: "
                                      "python -m reformation.config.schema > docs/scenario.md")
    for word in ("feedforward", "record_every", "neighbor_search", "waypoints", "obstacles[0].motion"):
        assert word in doc, word


def test_the_module_prints_the_reference():
    proc = subprocess.run([sys.executable, "-m", "reformation.config.schema"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout == schema_markdown()


def test_unknown_table_suggests_the_nearest():
    with pytest.raises(InputError) as err:
        schema_rows("agent")
    assert str(err.value).startswith("unknown table 'agent'; did you mean 'agents'? (tables: scenario, simulation")
    with pytest.raises(InputError) as err:
        schema_text("avoidance.papr")
    assert str(err.value).startswith("unknown table 'avoidance.papr'; did you mean 'avoidance.paper'?")


def test_reformation_schema_agents(capsys):
    from reformation.cli.main import main

    assert main(["schema", "agents"]) == 0
    out = capsys.readouterr().out
    assert out == schema_text("agents")
    assert out.startswith("[agents]")
    for f in dataclasses.fields(sc.AgentsConfig):
        assert f"agents.{f.name}" in out
    assert "[simulation]" not in out


def test_reformation_schema_unknown_table_exits_2_with_one_line():
    proc = subprocess.run([sys.executable, "-m", "reformation.cli", "schema", "agent"], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "unknown table 'agent'; did you mean 'agents'?" in proc.stderr


def test_reformation_schema_without_a_table_prints_every_table():
    proc = subprocess.run([sys.executable, "-m", "reformation.cli", "schema"], capture_output=True, text=True)
    assert proc.returncode == 0
    assert proc.stdout == schema_text()
    for table in TABLES:
        assert f"[{table}" in proc.stdout or table == "scenario"
