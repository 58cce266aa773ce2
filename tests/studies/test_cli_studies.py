"""The command line of studies: sweep, summarize, run --episodes, compare on one scenario."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from reformation.cli.main import main

STUDY = """\
[study]
scenario = "paper-linear"
laws = ["paper", "corrected"]
episodes = 2
[study.grid]
"avoidance.gain" = [0.4, 0.8]
"simulation.duration" = [{d}]
"""


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_sweep_then_summarize(tmp_path, capsys):
    study = tmp_path / "s.toml"
    study.write_text(STUDY.format(d=5.0))
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out), "--workers", "0"]) == 0
    text = capsys.readouterr().out
    assert "4 cells x 2 episodes (paper, corrected) on this process" in text and "4 cells run, 8 rows written" in text
    assert main(["sweep", str(study), "--out", str(out), "--workers", "0"]) == 0
    assert "4 cells already there" in capsys.readouterr().out
    study.write_text(STUDY.format(d=6.0))
    assert main(["sweep", str(study), "--out", str(out), "--workers", "0"]) == 2
    assert "different study" in one_line(capsys.readouterr().err)
    assert main(["summarize", str(out), "--format", "png"]) == 0
    text = capsys.readouterr().out
    assert "# summarize" in text and "| 3 | corrected | 0.800 | 5 | 2 |" in text
    assert main(["summarize", str(out), "--format", "gif"]) == 2
    assert "--format" in one_line(capsys.readouterr().err)
    assert main(["summarize", str(tmp_path)]) == 2
    assert "results.parquet" in one_line(capsys.readouterr().err)


def test_sweep_refuses_workers_with_a_scheduler(tmp_path, capsys):
    study = tmp_path / "s.toml"
    study.write_text(STUDY.format(d=5.0))
    assert main(["sweep", str(study), "--out", str(tmp_path / "o"), "--workers", "2", "--scheduler", "x:1"]) == 2
    assert "--workers must be left out with --scheduler" in one_line(capsys.readouterr().err)
    assert not (tmp_path / "o").exists()


def test_run_episodes_is_a_monte_carlo_with_an_aggregate(tmp_path, capsys):
    from reformation.config.scenario import load_scenario
    from reformation.studies.episodes import Randomization, simulate_episodes

    out = tmp_path / "mc"
    assert main(["run", "paper-linear", "--set", "simulation.duration=30", "--episodes", "6",
                 "--randomize", "position_std=0.2,obstacle_velocity_std=0.02", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "== paper-linear: 6 episodes (seed 0) ==" in text and "collision rate [95% CI]" in text
    rows = pq.read_table(out / "episodes.parquet")
    ref = simulate_episodes(load_scenario("paper-linear", {"simulation.duration": 30.0}), 6,
                            randomization=Randomization(position_std=0.2, obstacle_velocity_std=0.02)).table.rows
    np.testing.assert_array_equal(rows.column("min_clearance").to_numpy(), ref["min_clearance"])
    assert rows.column("episode").to_pylist() == list(range(6))
    m = json.loads((out / "metrics.json").read_text())
    assert m["episodes"] == 6 and m["randomization"]["position_std"] == 0.2
    assert m["min_clearance_mean"] == pytest.approx(float(np.mean(ref["min_clearance"])), rel=1e-12)
    assert m["collision_rate"] == float(np.mean(ref["collisions"] > 0))
    assert sorted(p.name for p in out.iterdir()) == ["episodes.parquet", "metrics.json", "scenario.toml"]


@pytest.mark.parametrize("argv, needle", [
    (["run", "paper-linear", "--randomize", "position_std=0.2"], "--randomize needs --episodes"),
    (["run", "paper-linear", "--episodes", "2", "--randomize", "position_std"], "KEY=VALUE"),
    (["run", "paper-linear", "--episodes", "2", "--randomize", "position_std=x"], "must be a number"),
    (["run", "paper-linear", "--episodes", "2", "--randomize", "position_std=-1"], "--randomize.position_std must be >= 0"),
    (["run", "paper-linear", "--episodes", "0"], "--episodes must be an integer >= 1"),
    (["compare", "paper-linear", "--jobs", "2", "--scheduler", "x:1"], "--jobs must be left out with --scheduler"),
    (["compare", "papr-linear"], "unknown suite or scenario 'papr-linear'; did you mean 'paper-linear'?"),
])
def test_bad_study_options_get_one_line(argv, needle, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert needle in one_line(capsys.readouterr().err)
    assert not list(tmp_path.iterdir())                         # nothing written


def test_compare_takes_a_users_scenario_file(tmp_path, capsys):
    from reformation.config.scenario import load_scenario
    from reformation.outputs.save import scenario_toml

    path = tmp_path / "hex7.toml"
    text = scenario_toml(load_scenario("paper-circular", {"simulation.duration": 20.0})).replace(
        'name = "paper-circular"', 'name = "hex7"')
    path.write_text(text)
    assert main(["compare", str(path), "--laws", "paper,none", "--seeds", "2"]) == 0
    out = capsys.readouterr().out
    assert "| hex7 | paper | 2 |" in out and "| hex7 | none | 2 |" in out
