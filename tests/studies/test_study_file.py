"""Study files resolved into cells: order, designs, validation, fingerprints (no Dask here)."""

from __future__ import annotations

import numpy as np
import pytest

from errors import one_line_error
from reformation.config.scenario import load_scenario
from reformation.studies.study import load_study, parse_study, run_cell, study_toml

SHORT = {"simulation.duration": [20.0]}


def study(**table):
    table.setdefault("scenario", "paper-linear")
    return parse_study({"study": table})


def test_grid_cells_are_the_full_factorial_law_fastest():
    s = study(laws=["paper", "corrected"], grid={"avoidance.gain": [0.3, 0.5, 0.8], "topology.comm_range": [2.9, 3.0]})
    assert len(s) == 3 * 2 * 2                                        # gains x ranges x laws
    assert [(c.law, c.values["avoidance.gain"], c.values["topology.comm_range"]) for c in s.cells[:5]] == [
        ("paper", 0.3, 2.9), ("corrected", 0.3, 2.9), ("paper", 0.3, 3.0), ("corrected", 0.3, 3.0),
        ("paper", 0.5, 2.9)]
    assert [c.index for c in s.cells] == list(range(12))
    sc = s.cell_scenarios[7]                                          # corrected, gain 0.5, range 3.0
    assert (sc.avoidance.law, sc.avoidance.params["gain"], sc.topology.comm_range) == ("corrected", 0.5, 3.0)


def test_default_law_is_the_scenarios_own_and_episodes_default_one():
    s = study()
    assert s.laws == ("paper",) and s.episodes == 1 and len(s) == 1 and s.keys == ()


def test_latin_hypercube_puts_one_point_in_every_stratum_of_every_key():
    n = 10
    s = study(sample={"n": n, "method": "lhs", "avoidance.gain": {"range": [0.2, 1.2]},
                      "sensing.noise_std": {"range": [0.0, 0.05]}})
    assert len(s) == n
    for key, (lo, hi) in {"avoidance.gain": (0.2, 1.2), "sensing.noise_std": (0.0, 0.05)}.items():
        x = np.array([c.values[key] for c in s.cells])
        strata = np.floor((x - lo) / (hi - lo) * n).astype(int)
        assert sorted(strata) == list(range(n)), key             # the defining property of a Latin hypercube


def test_random_design_stays_in_its_range_and_choices_come_from_the_list():
    choices = [[-0.1, -0.1], [-0.2, -0.1], [-0.15, -0.05]]
    s = study(sample={"n": 30, "method": "random", "avoidance.gain": {"range": [0.3, 0.4]},
                      "obstacles[0].velocity": {"choices": choices}})
    gains = [c.values["avoidance.gain"] for c in s.cells]
    assert all(0.3 <= g < 0.4 for g in gains) and len(set(gains)) == 30
    picked = [c.values["obstacles[0].velocity"] for c in s.cells]
    assert all(p in choices for p in picked) and len({tuple(p) for p in picked}) == 3
    again = study(sample={"n": 30, "method": "random", "avoidance.gain": {"range": [0.3, 0.4]},
                          "obstacles[0].velocity": {"choices": choices}})
    assert again.fingerprint == s.fingerprint                      # seeded: the same points
    other = study(seed=1, sample={"n": 30, "method": "random", "avoidance.gain": {"range": [0.3, 0.4]},
                                  "obstacles[0].velocity": {"choices": choices}})
    assert other.fingerprint != s.fingerprint


def test_grid_times_sample():
    s = study(laws=["paper", "corrected"], grid={"avoidance.protection_radius": [0.7, 0.8]},
              sample={"n": 3, "sensing.noise_std": {"range": [0.0, 0.01]}})
    assert len(s) == 2 * 3 * 2
    assert s.keys == ("avoidance.protection_radius", "sensing.noise_std")


@pytest.mark.parametrize("table, words", [
    ({"grid": {"avoidance.law": ["paper"]}}, ["study.grid", "avoidance.law", "study.laws"]),
    ({"grid": {"simulation.seed": [1, 2]}}, ["simulation.seed", "study.seed"]),
    ({"grid": {"avoidance.gain": []}}, ["avoidance.gain", "non-empty list"]),
    ({"grid": {"avoidance.gain": [0.3, 0.3]}}, ["repeat", "0.3"]),
    ({"grid": {"gain": [0.3]}}, ["dotted scenario keys", "'gain'"]),
    ({"grid": {"avoidance.gain": [0.3, "high"]}}, ["cell 1", "avoidance.gain", "finite number", "'high'"]),
    ({"grid": {"avoidance.gian": [0.3]}}, ["cell 0", "gian"]),
    ({"laws": ["apf"], "grid": {"avoidance.gain": [0.3], "avoidance.estimation_interval": [0.1]}},
     ["cell 0", "apf", "estimation_interval"]),
    ({"laws": ["orcaa"]}, ["orcaa", "did you mean 'orca'"]),
    ({"laws": []}, ["study.laws", "non-empty"]),
    ({"episodes": 0}, ["study.episodes", ">= 1", "0"]),
    ({"seed": -1}, ["study.seed", "-1"]),
    ({"epsiodes": 3}, ["study.epsiodes", "did you mean 'episodes'"]),
    ({"randomization": {"position_std": -1}}, ["position_std", "-1"]),
    ({"sample": {"avoidance.gain": {"range": [0, 1]}}}, ["study.sample.n", "must be given"]),
    ({"sample": {"n": 3, "method": "sobol", "avoidance.gain": {"range": [0, 1]}}}, ["method", "lhs", "sobol"]),
    ({"sample": {"n": 3, "avoidance.gain": {"range": [1, 0]}}}, ["range", "low < high", "[1, 0]"]),
    ({"sample": {"n": 3, "avoidance.gain": [0, 1]}}, ["avoidance.gain", "range = [low, high]"]),
    ({"sample": {"n": 3}}, ["study.sample", "at least one"]),
    ({"grid": {"avoidance.gain": [0.3]}, "sample": {"n": 2, "avoidance.gain": {"range": [0, 1]}}},
     ["different keys", "avoidance.gain"]),
])
def test_bad_studies_get_one_line_naming_the_field(table, words):
    msg = one_line_error(lambda: study(**table))
    for w in words:
        assert w in msg, (w, msg)


def test_file_level_errors(tmp_path):
    assert "[study]" in one_line_error(lambda: parse_study({"grid": {}}))
    f = tmp_path / "s.toml"
    f.write_text("[study\n")
    assert "not valid TOML" in one_line_error(lambda: load_study(f))
    assert "does not exist" in one_line_error(lambda: load_study(tmp_path / "missing.toml"))
    assert "a directory" in one_line_error(lambda: load_study(tmp_path))


def test_a_relative_scenario_path_is_read_beside_the_study_file(tmp_path, monkeypatch):
    (tmp_path / "mine").mkdir()
    text = load_scenario("paper-circular").name
    from reformation.outputs.save import scenario_toml

    (tmp_path / "mine" / "hex.toml").write_text(scenario_toml(load_scenario("paper-circular")))
    (tmp_path / "mine" / "study.toml").write_text('[study]\nscenario = "hex.toml"\nepisodes = 2\n')
    monkeypatch.chdir(tmp_path)                                   # not the study file's folder
    s = load_study("mine/study.toml")
    assert s.scenario.name == text and s.episodes == 2


def test_the_resolved_study_reads_back_to_the_same_fingerprint(tmp_path):
    s = study(laws=["paper", "corrected:gain=0.4"], episodes=3, randomization={"position_std": 0.1},
              grid={"topology.comm_range": [2.9, 3.0], "obstacles[0].velocity": [[-0.1, -0.1], [-0.2, -0.1]]},
              sample={"n": 2, "sensing.noise_std": {"range": [0.0, 0.01]}})
    from reformation.outputs.save import scenario_toml

    (tmp_path / "scenario.toml").write_text(scenario_toml(s.scenario))
    (tmp_path / "study.toml").write_text(study_toml(s))
    back = load_study(tmp_path / "study.toml")
    assert back.fingerprint == s.fingerprint and len(back) == len(s) == 2 * 2 * 2 * 2
    changed = study(laws=["paper", "corrected:gain=0.4"], episodes=4, randomization={"position_std": 0.1},
                    grid={"topology.comm_range": [2.9, 3.0], "obstacles[0].velocity": [[-0.1, -0.1], [-0.2, -0.1]]},
                    sample={"n": 2, "sensing.noise_std": {"range": [0.0, 0.01]}})
    assert changed.fingerprint != s.fingerprint


def test_a_cell_is_the_scenario_with_the_law_switched_then_its_values_set():
    """The cell's rows against a run built the other way: load_scenario with --law and --set."""
    from reformation.studies.episodes import Randomization, simulate_episodes

    s = study(laws=["corrected"], episodes=3, seed=5, randomization={"position_std": 0.2},
              grid={"avoidance.gain": [0.7], **SHORT})
    cols = run_cell(s.task(s.cells[0]))
    ref = simulate_episodes(load_scenario("paper-linear", {"avoidance.gain": 0.7, "simulation.duration": 20.0},
                                          law="corrected"), 3, seed=5,
                            randomization=Randomization(position_std=0.2)).table
    for name, v in ref.rows.items():
        np.testing.assert_array_equal(cols[name], v, err_msg=name)
    np.testing.assert_array_equal(cols["path_length"], ref.arrays["path_length"].sum(axis=1))
    assert cols["wall_time"].shape == (3,) and cols["wall_time"][0] > 0
    assert "recovery_time" in cols["__null__"]
