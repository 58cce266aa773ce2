"""Comparison of laws on suites, its tables and figures, and the closed-loop audit."""

import argparse
import csv
import math
import statistics

import pytest

from reformation.studies.audit import closed_loop_audit, parse_law_spec
from reformation.avoidance import law_names, switch_law
from reformation.studies.compare import (
    METRICS, aggregate, compare, compare_runs, comparison_figures, default_laws,
    law_scenario, markdown_table, write_table,
)
from reformation.cli.compare import add_compare_parser
from reformation.config.scenario import parse_scenario, scenario_to_dict
from reformation.sim import simulate
from reformation.studies.suites import make_suite
from reformation.config.validation import InputError

LAWS = ["paper", "none"]


@pytest.fixture(scope="module")
def tiny_suite():
    """Head-on encounters only, two seeds (so the std is not trivially 0), as generated."""
    return [item for item in make_suite("encounters", seeds=2, seed=1) if item[0] == "head-on"]


@pytest.fixture(scope="module")
def rows(tiny_suite):
    return compare(tiny_suite, LAWS)


def _reference(scenario, law):
    """One run's metrics, reached without compare.py and without the engine it runs on.

    What is independent of what: compare_runs switches the law with law_scenario
    (switch_law), simulates with record=False, which goes through the compiled engine
    (simulation.backend = "auto"), and reduces the per-agent metrics in run_metrics; the
    rows are then averaged by aggregate (numpy mean and std). Here the law is switched by
    hand (the suite's scenarios use "none", a law of another family than "paper", so the new
    law starts from its own defaults: avoidance = {"law": law}), the run goes through the
    NumPy engine (the reference engine, simulation.backend = "numpy"), and the test sums and
    averages with the statistics module. Shared with compare: the scenario parser and the
    definitions of the metrics (checked against hand values in tests/metrics)."""
    raw = scenario_to_dict(scenario)
    assert raw["avoidance"] == {"law": "none"}
    raw["avoidance"] = {"law": law}
    raw["simulation"] = {**raw["simulation"], "backend": "numpy"}
    result = simulate(parse_scenario(raw), record=False)
    assert result.engine == "numpy"
    return result.metrics


def test_rows_have_every_key_and_finite_numbers(rows):
    assert [(r["scenario"], r["law"], r["runs"]) for r in rows] == [("head-on", "paper", 2), ("head-on", "none", 2)]
    for r in rows:
        for key, _, _ in METRICS:
            if key == "formation_restored":
                assert 0.0 <= r["formation_restored_share"] <= 1.0
                continue
            for stat in ("mean", "std"):
                value = r[f"{key}_{stat}"]
                assert value is None if key == "recovery_time" and r["recovery_time_count"] == 0 else math.isfinite(value)
        assert isinstance(r["law_params"], str)


def test_mean_and_std_match_a_hand_computation(rows, tiny_suite):
    # compare's rows come from the compiled engine; the reference from the NumPy engine
    # (tests/sim/test_compiled.py: the same positions to 1e-12 m, the same discrete metrics), so
    # counts and flags are compared exactly and the continuous metrics to rounding.
    assert simulate(tiny_suite[0][2], record=False).engine == "compiled"
    for r in rows:
        ms = [_reference(s, r["law"]) for _, _, s in tiny_suite]
        per_seed = {
            "collisions": [m["collisions"] for m in ms],
            "min_clearance": [m["min_clearance"] for m in ms],
            "links_broken": [m["links_broken"] for m in ms],
            "final_formation_error": [m["final_formation_error"] for m in ms],
            "path_length": [math.fsum(m["path_length"]) for m in ms],
            "intervention_effort": [math.fsum(m["intervention_effort"]) for m in ms],
        }
        for key, values in per_seed.items():
            if key in ("collisions", "links_broken"):
                assert r[f"{key}_mean"] == statistics.fmean(values)
                assert r[f"{key}_std"] == statistics.pstdev(values)
                continue
            assert r[f"{key}_mean"] == pytest.approx(statistics.fmean(values), rel=1e-12, abs=1e-15)
            assert r[f"{key}_std"] == pytest.approx(statistics.pstdev(values), rel=1e-9, abs=1e-12)
        recovery = [m["recovery_time"] for m in ms if m["recovery_time"] is not None]
        assert r["recovery_time_count"] == len(recovery)
        if recovery:
            assert r["recovery_time_mean"] == pytest.approx(statistics.fmean(recovery), rel=1e-12)
        else:
            assert r["recovery_time_mean"] is None and r["recovery_time_std"] is None
        assert r["formation_restored_share"] == statistics.fmean(m["formation_restored"] for m in ms)
        # the two seeds differ, so the std is a real check of the spread, not 0 == 0
        assert len(set(per_seed["min_clearance"])) == 2 and r["min_clearance_std"] > 0
    none = rows[1]
    assert none["intervention_effort_mean"] == 0.0
    assert rows[0]["intervention_effort_mean"] > 0.0


def test_aggregate_recovery_time_over_defined_seeds():
    base = {"scenario": "s", "law": "l", "law_params": "", "collisions": 0, "min_clearance": 1.0, "links_broken": 1,
            "final_formation_error": 0.0, "formation_restored": True, "path_length": 1.0, "intervention_effort": 0.0,
            "deadlocked_agents": 0, "wall_collisions": 0}
    runs = [{**base, "seed_index": k, "recovery_time": t} for k, t in enumerate([2.0, None, 4.0])]
    (row,) = aggregate(runs)
    assert (row["recovery_time_mean"], row["recovery_time_std"], row["recovery_time_count"]) == (3.0, 1.0, 2)
    (row,) = aggregate([{**base, "seed_index": 0, "recovery_time": None}])
    assert (row["recovery_time_mean"], row["recovery_time_std"], row["recovery_time_count"]) == (None, None, 0)


def test_overrides_and_suite_by_name():
    runs = compare_runs("encounters", ["corrected"], seeds=1, overrides={"simulation.duration": 2.0})
    assert [(r["scenario"], r["seed_index"]) for r in runs] == [("head-on", 0), ("crossing", 0), ("overtaking", 0)]
    assert all(r["path_length"] > 0 for r in runs)


def test_law_switch_keeps_only_accepted_parameters(tiny_suite):
    s = tiny_suite[0][2]
    assert law_scenario(s, "none").avoidance.params == {}
    switched = law_scenario(s, "paper:cross_sign=textbook,gain=0.4")
    assert switched.avoidance.law == "paper"
    assert switched.avoidance.params["cross_sign"] == "textbook" and switched.avoidance.params["gain"] == 0.4


def test_own_defaults_drop_shared_parameters(tiny_suite):
    s = law_scenario(tiny_suite[0][2], "paper:gain=0.4")
    assert law_scenario(s, "corrected").avoidance.params["gain"] == 0.4           # shared name carries over
    assert law_scenario(s, "corrected", own_defaults=True).avoidance.params["gain"] == 0.5   # the law's default


def test_worker_processes_give_the_same_runs(tiny_suite):
    short = {"simulation.duration": 2.0}
    assert compare_runs(tiny_suite, LAWS, overrides=short, jobs=2) == compare_runs(tiny_suite, LAWS, overrides=short)


def test_write_table_round_trips(rows, tmp_path):
    md, csv_path = write_table(rows, tmp_path)
    assert md.read_text() == markdown_table(rows)
    assert "| head-on | paper |" in md.read_text()
    with csv_path.open(newline="") as fh:
        back = list(csv.DictReader(fh))
    assert len(back) == len(rows)
    for r, b in zip(rows, back):
        assert (b["scenario"], b["law"], int(b["runs"])) == (r["scenario"], r["law"], r["runs"])
        for key, value in r.items():
            if isinstance(value, float):
                assert float(b[key]) == value
            elif value is None:
                assert b[key] == ""
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_figures(rows, tmp_path):
    paths = comparison_figures(rows, tmp_path)
    assert {p.name for p in paths} == {f"comparison_{key}.png" for key, _, _ in METRICS}
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)


def test_default_laws():
    laws = default_laws()
    assert laws[:2] == ["paper", "corrected"] and set(laws) <= set(law_names())
    assert ("none" in laws) == ("none" in law_names())


def test_unknown_law_suggests(tiny_suite):
    with pytest.raises(InputError, match="unknown law 'corected'; did you mean 'corrected'"):
        compare(tiny_suite, ["paper", "corected"])


def test_unknown_suite_suggests():
    with pytest.raises(InputError, match="did you mean 'paper'"):
        compare("papr", ["paper"], seeds=1)


def test_cli_handler_prints_the_table(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="reformation")
    add_compare_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["compare", "encounters", "--laws", "none,corrected", "--seeds", "1",
                              "--set", "simulation.duration=2.0", "--out", str(tmp_path), "--no-figures"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "| crossing | corrected | 1 |" in out
    assert {p.name for p in tmp_path.iterdir()} == {"comparison.md", "comparison.csv"}
    bad = parser.parse_args(["compare", "encounters", "--laws", "nonee"])
    with pytest.raises(InputError, match="did you mean 'none'"):
        bad.func(bad)


def test_parse_law_spec():
    assert parse_law_spec("paper:cross_sign=textbook,approach_gate=false") == (
        "paper", {"cross_sign": "textbook", "approach_gate": False})
    assert parse_law_spec(("corrected", None)) == ("corrected", {})
    with pytest.raises(InputError, match="key=value"):
        parse_law_spec("paper:gain")


@pytest.fixture(scope="module")
def closed_loop():
    return closed_loop_audit(["none", "corrected", "paper"], encounters=20, seed=0)


def test_closed_loop_audit_rows(closed_loop):
    for r in closed_loop:
        assert r["encounters"] == 20 and 0 <= r["collided"] <= 20
        assert r["share_collided"] == r["collided"] / 20
        assert 0 <= r["min_min_clearance"] <= r["mean_min_clearance"]
    none = closed_loop[0]
    assert none["collided"] == none["nominal_collided"]        # no avoidance: the drawn miss distances


def test_closed_loop_none_collides_more_often_than_corrected(closed_loop):
    """Seed 0, 20 encounters, oracle sensing: none 7 collisions, corrected 0, paper 0.

    Cross-checked: none's 7 are its 7 drawn nominal miss distances below the collision radius
    (the geometry, apart from the simulation). corrected's and paper's 0 are recorded from this
    run and only guard against change. The strict ">" is what the comparison means (with 0 and
    0 a ">=" would pass for a no-avoidance law too)."""
    none, corrected, paper = closed_loop
    assert none["collided"] == none["nominal_collided"] == 7
    assert corrected["collided"] == 0 and paper["collided"] == 0          # recorded: guards against change
    assert none["collided"] > corrected["collided"]
    assert corrected["mean_min_clearance"] > none["mean_min_clearance"]
    assert corrected["min_min_clearance"] >= corrected["collision_radius"] > none["min_min_clearance"]


def test_closed_loop_audit_is_reproducible(closed_loop):
    assert closed_loop_audit(["none", "corrected", "paper"], encounters=20, seed=0) == closed_loop


def test_closed_loop_bad_input():
    with pytest.raises(InputError, match="encounters must be a positive integer"):
        closed_loop_audit(["none"], encounters=0)
    with pytest.raises(InputError, match="did you mean"):
        closed_loop_audit(["corected"], encounters=2)
