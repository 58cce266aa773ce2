"""The avoidance atlas: encounter geometry, the built-in studies, reproducible cells, and a
slice of the atlas checked against separate ``reformation run`` invocations."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reformation as rf
from reformation.config.validation import InputError
from reformation.outputs.save import scenario_toml
from reformation.studies.atlas import atlas_cells, atlas_figures, atlas_markdown, atlas_summary, median_interval
from reformation.studies.study import builtin_studies, load_study, parse_study, run_cell
from reformation.studies.sweep import read_results, sweep

BIN = Path(sys.executable).parent


def builtin(name: str) -> dict:
    return tomllib.loads((resources.files("reformation.studies") / "builtin" / f"{name}.toml").read_text())


def small(name: str, episodes: int = 24, **encounter) -> dict:
    raw = builtin(name)
    raw["study"]["episodes"] = episodes
    raw["study"]["encounter"].update(encounter)
    return raw


def obstacle(study, index):
    o = study.cell_scenarios[index].obstacles[0]
    return np.asarray(o.position), np.asarray(o.velocity)


# --- the geometry, by hand ------------------------------------------------------------------

def test_head_on_encounter_placed_by_hand():
    # The encounter scenario's reference: from (0, 0) at (0.1, 0) m/s, so at t_c = 20 s it is at
    # q = (2, 0). Head-on (180 deg) at twice its speed: v_o = (-0.2, 0); relative velocity
    # w = v_o - v = (-0.3, 0), |w| = 0.3; the left normal of w is (-w_y, w_x) / |w| = (0, -1), so
    # miss 0.3 puts the obstacle at (2, -0.3) at t_c, and at (2, -0.3) - 20 (-0.2, 0) = (6, -0.3)
    # at t = 0.
    study = parse_study(small("atlas-encounter", approach_angle=180.0, miss_distance=[0.3, -0.6]))
    assert [c.law for c in study.cells[:6]] == ["paper", "corrected", "apf", "orca", "cbf", "none"]
    pos, vel = obstacle(study, 0)
    np.testing.assert_allclose(pos, [6.0, -0.3], atol=1e-12)
    np.testing.assert_allclose(vel, [-0.2, 0.0], atol=1e-15)
    assert study.cells[0].values["encounter.relative_speed"] == pytest.approx(0.3, abs=1e-15)
    pos, _ = obstacle(study, 6)                                    # miss -0.6: the other side
    np.testing.assert_allclose(pos, [6.0, 0.6], atol=1e-12)


def test_crossing_encounter_placed_by_hand():
    # 90 deg at the same speed: v_o = (0, 0.1), w = (-0.1, 0.1), |w| = 0.1 sqrt 2; left normal
    # (-0.1, -0.1) / |w| = -(1, 1) / sqrt 2; miss 0 -> at q = (2, 0) at t_c: origin (2, -2).
    study = parse_study(small("atlas-encounter", approach_angle=90.0, speed_ratio=1.0, miss_distance=0.0))
    pos, vel = obstacle(study, 0)
    np.testing.assert_allclose(pos, [2.0, -2.0], atol=1e-12)
    np.testing.assert_allclose(vel, [0.0, 0.1], atol=1e-15)
    assert study.cells[0].values["encounter.relative_speed"] == pytest.approx(0.1 * math.sqrt(2), rel=1e-14)


@settings(max_examples=60, deadline=None)
@given(angle=st.floats(0, 360), ratio=st.floats(0, 5), miss=st.floats(-1, 1))
def test_the_reference_motions_pass_at_the_miss_distance_at_the_encounter_time(angle, ratio, miss):
    """Closest approach of the straight-line reference motions: at t_c, at |miss| (a separate
    computation from the placement: the minimum of |o(t) - q(t)| over t, in closed form)."""
    rel = math.hypot(ratio * math.cos(math.radians(angle)) - 1, ratio * math.sin(math.radians(angle)))
    if rel < 1e-6:
        return
    study = parse_study(small("atlas-encounter", approach_angle=angle, speed_ratio=ratio, miss_distance=miss))
    pos, vel = obstacle(study, 0)
    ref_vel = np.array([0.1, 0.0])
    d0, w = pos - 0.0, vel - ref_vel                     # relative position at t = 0 (q(0) = 0), velocity
    t_star = -float(d0 @ w) / float(w @ w)
    closest = np.hypot(*(d0 + t_star * w))
    assert t_star == pytest.approx(20.0, abs=1e-9)
    assert closest == pytest.approx(abs(miss), abs=1e-9)
    assert study.cells[0].values["encounter.relative_speed"] == pytest.approx(0.1 * rel, rel=1e-9)


def test_formation_encounter_meets_agent_4_in_its_slot():
    # paper-linear: the reference leaves (-1, -1) at t = 30 s at (0.1, 0.1) m/s, so at t_c = 60 s
    # it is at (2, 2); agent 4's slot is offset (-3, -1.2): q = (-1, 0.8). Miss 0: the obstacle is
    # there at t = 60 s.
    study = parse_study(small("atlas-formation", approach_angle=90.0, miss_distance=0.0))
    pos, vel = obstacle(study, 0)
    np.testing.assert_allclose(pos + 60.0 * vel, [-1.0, 0.8], atol=1e-12)
    np.testing.assert_allclose(np.hypot(*vel), 1.5 * 0.1 * math.sqrt(2), rtol=1e-14)


@pytest.mark.parametrize("change, message", [
    ({"speed_ratio": 1.0, "approach_angle": 0.0}, "relative speed 0"),
    ({"sideways": 1.0}, "unknown key 'study.encounter.sideways'"),
    ({"agent": 9}, "study.encounter.agent must be an agent number from 1 to 1"),
    ({"time": 99.0}, "study.encounter.time must be a time within the run"),
    ({"speed_ratio": -1.0}, "study.encounter.speed_ratio must be >= 0"),
    ({"miss_distance": [0.1, 0.1]}, "without repeats"),
])
def test_bad_encounters_are_one_line_errors(change, message):
    with pytest.raises(InputError, match=message) as err:
        parse_study(small("atlas-encounter", **change))
    assert "\n" not in str(err.value)


def test_a_standing_reference_has_no_encounter_direction():
    raw = small("atlas-encounter")
    raw["study"]["encounter"]["time"] = 1.0
    raw["study"]["scenario"] = "paper-linear"          # its reference waits until t = 30 s
    with pytest.raises(InputError, match=r"needs the reference to move at study.encounter.time = 1 s"):
        parse_study(raw)


# --- the built-in studies ---------------------------------------------------------------------

def test_builtin_studies_are_listed_and_resolve():
    names = builtin_studies()
    assert set(names) == {"atlas-encounter", "atlas-speed", "atlas-sensing", "atlas-formation", "atlas-noise"}
    for name in names:
        study = load_study(name)
        assert study.laws == ("paper", "corrected", "apf", "orca", "cbf", "none")      # every law, every slice
        # 2,400 episodes: the 95% Wilson half-width of any rate is at most 1.96 sqrt(1/4 / 2400) = 2.0 pp
        assert study.episodes == 2400 and 1.96 * math.sqrt(0.25 / study.episodes) <= 0.0201
    out = subprocess.run([str(BIN / "reformation"), "studies"], capture_output=True, text=True, check=True).stdout
    assert [line.split()[0] for line in out.splitlines()] == sorted(names)


def test_study_resolves_to_the_same_fingerprint_through_its_toml(tmp_path):
    from reformation.studies.study import study_toml

    study = parse_study(small("atlas-sensing"))
    (tmp_path / "scenario.toml").write_text(scenario_toml(study.scenario))
    (tmp_path / "study.toml").write_text(study_toml(study))
    again = load_study(tmp_path / "study.toml")
    assert again.fingerprint == study.fingerprint and len(again) == len(study) == 120


# --- reproducible cells, and a slice against separate runs ------------------------------------

def test_noise_slice_sets_the_sensing_noise_of_each_cell():
    study = parse_study(small("atlas-noise"))
    assert len(study) == 5 * 5 * 6
    for cell in study.cells:
        s = study.cell_scenarios[cell.index]
        assert s.sensing.noise_std == cell.values["sensing.noise_std"]
        assert s.sensing.sampling_period == cell.values["sensing.sampling_period"]
        assert s.avoidance.law == cell.law
    assert {c.values["sensing.noise_std"] for c in study.cells} == {0.0, 0.005, 0.01, 0.02, 0.05}


@pytest.mark.parametrize("name, change", [
    ("atlas-speed", {"approach_angle": 0.0, "speed_ratio": [0.5]}),
    ("atlas-noise", {}),              # noisy samples: the episodes draw during the run
])
def test_a_cell_rerun_gives_the_same_rows(name, change):
    raw = small(name, episodes=30, **change)
    if name == "atlas-noise":
        raw["study"]["grid"] = {"sensing.noise_std": [0.02], "sensing.sampling_period": [0.1]}
        raw["study"]["laws"] = ["corrected", "cbf", "orca"]
    study = parse_study(raw)
    for cell in study.cells[:3]:
        a, b = run_cell(study.task(cell)), run_cell(study.task(cell))
        for name in a:
            if name != "wall_time":
                assert np.array_equal(np.asarray(a[name]), np.asarray(b[name])) if name == "__null__" else \
                    np.array_equal(a[name], b[name], equal_nan=True), name


@pytest.mark.parametrize("name", ["atlas-encounter", "atlas-noise"])
def test_a_slice_equals_separate_run_invocations(tmp_path, name):
    """Two cells of the atlas swept in this process; each cell's scenario written out and run
    by `reformation run FILE --episodes B --randomize ...` in a subprocess: the same episodes,
    metric by metric (the study's seed is the run's simulation.seed). The noise slice draws
    noisy samples during the run, from each episode's own stream, on both engines (cbf runs
    on the NumPy engine)."""
    if name == "atlas-encounter":
        raw = small(name, episodes=40, approach_angle=[150.0], miss_distance=[0.0, 0.3])
        raw["study"]["laws"] = ["paper", "corrected"]
    else:
        raw = small(name, episodes=40)
        raw["study"]["grid"] = {"sensing.noise_std": [0.02], "sensing.sampling_period": [0.1]}
        raw["study"]["laws"] = ["corrected", "cbf"]
    study = parse_study(raw)
    sweep(study, tmp_path / "sweep", workers=0)
    table = read_results(tmp_path / "sweep")
    rnd = study.randomization
    for cell in study.cells:
        s = study.cell_scenarios[cell.index]
        s = rf.config.scenario.with_overrides(s, {"simulation.seed": study.seed})
        path = tmp_path / f"cell{cell.index}.toml"
        path.write_text(scenario_toml(s))
        out = tmp_path / f"run{cell.index}"
        subprocess.run([str(BIN / "reformation"), "run", str(path), "--episodes", str(study.episodes), "--out",
                        str(out), "--randomize", f"position_std={rnd.position_std},obstacle_position_std="
                        f"{rnd.obstacle_position_std},obstacle_velocity_std={rnd.obstacle_velocity_std}"],
                       check=True, capture_output=True)
        runs = pq.read_table(out / "episodes.parquet")
        mine = table.filter(table.column("cell").to_numpy() == cell.index)
        for name in ("collisions", "min_clearance", "links_broken", "formation_restored", "path_length"):
            assert mine.column(name).to_pylist() == runs.column(name).to_pylist(), (cell.index, name)


# --- the atlas tables and figures -------------------------------------------------------------

def test_atlas_cells_count_by_hand(tmp_path):
    import pyarrow as pa

    # Two laws, x in {0, 90}, y in {0}; law a: 1 collision of 4 at x = 0, none of 4 at x = 90;
    # law b: 4 of 4 at x = 0. Wilson interval of 1/4 (scipy): [0.0456, 0.6994].
    rows = {"cell": [0] * 4 + [1] * 4 + [2] * 4, "law": ["a"] * 8 + ["b"] * 4,
            "x": [0.0] * 4 + [90.0] * 4 + [0.0] * 4, "y": [0.0] * 12,
            "collisions": [1, 0, 0, 0] + [0] * 4 + [2, 1, 1, 3], "links_broken": [0] * 12,
            "formation_restored": [True] * 12, "min_clearance": [0.1, 0.5, 0.6, 0.7] + [1.0] * 4 + [0.05] * 4,
            "recovery_time": [None] * 12}
    table = pa.table(rows)
    c = atlas_cells(table, "x", "y")
    assert list(c) == ["a", "b"]
    assert c["a"]["collision"].tolist() == [[0.25, 0.0]]
    assert c["a"]["collision_low"][0, 0] == pytest.approx(0.0456, abs=1e-4)
    assert c["a"]["collision_high"][0, 0] == pytest.approx(0.6994, abs=1e-4)
    assert c["a"]["clearance_median"][0, 0] == 0.55
    assert np.isnan(c["b"]["collision"][0, 1]) and c["b"]["collision"][0, 0] == 1.0
    md = atlas_markdown(table, "x", "y")
    # pooled: 1 of 8, Wilson [2.2, 47.1] (the formula, in test_link_and_recovery_summaries_by_hand)
    lo, hi = wilson_by_hand(1, 8)
    assert (f"| a | 8 | 12.5% [{100 * lo:.1f}, {100 * hi:.1f}] | 25.0% [4.6, 69.9] at x 0, y 0 | 0 of 2 | "
            "0.00% [0.00, 32.4] | 100.00% [67.6, 100.00] | - (0) | - (0) |") in md   # near 0, 100: 2 decimals
    assert "P(link break) % [95% CI]" not in md            # no link broke: no link tables
    paths = atlas_figures(table, "x", "y", tmp_path / "atlas")
    assert [p.name for p in paths] == ["atlas-collision.png", "atlas-difference.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)


def wilson_by_hand(k, n, z=1.959963984540054):
    """The Wilson score interval from its formula: (p + z^2 / 2n +- z sqrt(p (1 - p) / n +
    z^2 / 4n^2)) / (1 + z^2 / n), p = k / n."""
    p = k / n
    centre, half = p + z * z / (2 * n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n)


def test_wilson_by_hand_matches_known_values():
    # 0 of 20: [0, z^2 / (n + z^2)] = [0, 0.1611]; 1 of 4: [0.0456, 0.6994] (as above)
    assert wilson_by_hand(0, 20)[1] == pytest.approx(1.959963984540054 ** 2 / (20 + 1.959963984540054 ** 2))
    assert [round(v, 4) for v in wilson_by_hand(1, 4)] == [0.0456, 0.6994]


def test_median_interval_by_exact_binomial_coverage():
    # n = 10: the classic (x_(2), x_(9)), coverage 1 - 2 (1 + 10) / 1024 = 97.85%
    assert median_interval(np.arange(1.0, 11.0)) == (2.0, 9.0)
    assert median_interval(np.array([5.0, 1.0, np.nan, 3.0, 2.0, 4.0, 6.0])) == (1.0, 6.0)   # n = 6: 96.9%
    assert all(np.isnan(median_interval(np.arange(5.0))))                                  # n = 5: 93.8% < 95%
    for n in (6, 7, 11, 25, 100, 1001):
        x = np.arange(n, dtype=float) * 2.0          # x_(j) = 2 (j - 1)
        lo, hi = median_interval(x)
        j = int(lo / 2) + 1
        assert hi == 2.0 * (n - j)                    # symmetric: x_(n + 1 - j)
        tail = sum(math.comb(n, i) for i in range(j)) / 2 ** n                  # P(B <= j - 1)
        wider = sum(math.comb(n, i) for i in range(j + 1)) / 2 ** n              # P(B <= j)
        assert 1 - 2 * tail >= 0.95 and 1 - 2 * wider < 0.95, n


def test_link_and_recovery_summaries_by_hand():
    import pyarrow as pa

    # One law, two cells (x = 0, 1), y = 0. Cell x = 0: 10 episodes, links broke in 4 (the first
    # four), restored in 9 (all but the fourth), recovery times 3, 1, 2 where broken and restored.
    # Cell x = 1: 12 episodes, all broke; 10 restored, recovery times 10, 9, ..., 1; two never
    # recover (NaN).
    broken = [2, 1, 1, 3] + [0] * 6 + [1] * 12
    restored = [True, True, True, False] + [True] * 6 + [True] * 10 + [False] * 2
    recovery = [3.0, 1.0, 2.0, None] + [None] * 6 + [float(v) for v in range(10, 0, -1)] + [None] * 2
    rows = {"cell": [0] * 10 + [1] * 12, "law": ["a"] * 22, "x": [0.0] * 10 + [1.0] * 12, "y": [0.0] * 22,
            "collisions": [0] * 22, "links_broken": broken, "formation_restored": restored,
            "min_clearance": [1.0] * 22, "recovery_time": recovery}
    table = pa.table(rows)
    c = atlas_cells(table, "x", "y")["a"]
    assert c["break"].tolist() == [[0.4, 1.0]] and c["broke"].tolist() == [[4, 12]]
    np.testing.assert_allclose([c["break_low"][0, 0], c["break_high"][0, 0]], wilson_by_hand(4, 10), rtol=1e-12)
    np.testing.assert_allclose([c["break_low"][0, 1], c["break_high"][0, 1]], wilson_by_hand(12, 12), rtol=1e-12)
    np.testing.assert_allclose([c["restored_low"][0, 0], c["restored_high"][0, 0]], wilson_by_hand(9, 10),
                               rtol=1e-12)
    assert c["restored_given_break"].tolist() == [[0.75, 10 / 12]]
    np.testing.assert_allclose([c["restored_given_break_low"][0, 1], c["restored_given_break_high"][0, 1]],
                               wilson_by_hand(10, 12), rtol=1e-12)
    assert c["recovery_n"].tolist() == [[3, 10]]
    assert c["recovery_median"].tolist() == [[2.0, 5.5]] and c["recovery_mean"].tolist() == [[2.0, 5.5]]
    assert np.isnan(c["recovery_low"][0, 0])                 # 3 values: no 95% interval
    assert (c["recovery_low"][0, 1], c["recovery_high"][0, 1]) == (2.0, 9.0)    # x_(2), x_(9) of 1..10
    assert c["recovery_p90"][0, 1] == pytest.approx(9.1)     # linear interpolation: 1 + 0.9 * 9
    # pooled over the cells: 16 of 22 broke, 19 of 22 restored, 13 of 16 restored where broken;
    # recovery times 1, 1, 2, 2, 3, 3, 4, ..., 10 (13): median 4, x_(3) and x_(11) (n = 13:
    # P(B <= 2) = 92 / 8192 <= 0.025 < P(B <= 3) = 378 / 8192) = 2 and 8
    s = atlas_summary(table)["a"]
    assert (s["episodes"], s["broke"], s["recovery_n"], s["recovery_median"]) == (22, 16, 13, 4.0)
    np.testing.assert_allclose([s["break_low"], s["break_high"]], wilson_by_hand(16, 22), rtol=1e-12)
    np.testing.assert_allclose([s["restored_given_break_low"], s["restored_given_break_high"]],
                               wilson_by_hand(13, 16), rtol=1e-12)
    assert (s["recovery_low"], s["recovery_high"]) == (2.0, 8.0)
    md = atlas_markdown(table, "x", "y")
    lo, hi = wilson_by_hand(16, 22)
    assert f"| {100 * 16 / 22:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}] |" in md
    lo, hi = wilson_by_hand(13, 16)
    assert f"| 81.2% [{100 * lo:.1f}, {100 * hi:.1f}] (16) | 4.0 [2.0, 8.0], 90%: " in md
    assert "| a: P(link break) % [95% CI]; y \\ x | 0 | 1 |" in md
    lo, hi = wilson_by_hand(4, 10)
    assert f"| 0 | 40.0 [{100 * lo:.1f}, {100 * hi:.1f}] | 100.00 [" in md           # 12 of 12
    assert "| 0 | 75.0 (4); 2.0 [-] | 83.3 (12); 5.5 [2.0, 9.0] |" in md


def test_link_maps_are_drawn_where_links_break(tmp_path):
    import pyarrow as pa

    # x on a geometric axis (drawn at evenly spaced positions), two laws; law b breaks links
    xs = [0.05, 0.1, 0.2, 0.4]
    rows = {"cell": [], "law": [], "x": [], "y": [], "collisions": [], "links_broken": [],
            "formation_restored": [], "min_clearance": [], "recovery_time": []}
    for law in ("a", "b"):
        for x in xs:
            for y in (0.0, 1.0):
                for e in range(4):
                    rows["cell"].append(len(rows["cell"]) // 4)
                    rows["law"].append(law)
                    rows["x"].append(x)
                    rows["y"].append(y)
                    rows["collisions"].append(int(e == 0 and y == 1.0))
                    rows["links_broken"].append(int(law == "b" and e < 2))
                    rows["formation_restored"].append(True)
                    rows["min_clearance"].append(0.5)
                    rows["recovery_time"].append(5.0 if law == "b" and e < 2 else None)
    paths = atlas_figures(pa.table(rows), "x", "y", tmp_path / "m")
    assert [p.name for p in paths] == ["m-collision.png", "m-difference.png", "m-links.png"]
