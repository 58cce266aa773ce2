"""The command line: outputs, the resolved scenario, exit codes and one-line errors."""

import json
import os
import re
import subprocess
import sys

import pytest

from reformation.cli import main


def run_cli(*args):
    proc = subprocess.run([sys.executable, "-m", "reformation.cli", *args], capture_output=True, text=True)
    return proc.returncode, proc.stdout, proc.stderr


@pytest.fixture(scope="module")
def linear_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("linear")
    assert main(["run", "paper-linear", "--out", str(out)]) == 0
    return out


def test_run_writes_everything(linear_run):
    names = {p.name for p in linear_run.iterdir()}
    assert {"metrics.json", "trajectory.npz", "scenario.toml", "snapshots.png", "formation_error.png",
            "links.png", "clearance.png"} <= names
    assert not [n for n in names if n.endswith(".tmp")]
    m = json.loads((linear_run / "metrics.json").read_text())
    for key in ("min_clearance", "collisions", "links_broken", "links_recovered", "links_down_at_end",
                "extra_links", "max_simultaneous_outage", "final_formation_error", "formation_restored",
                "recovery_time", "steps", "dt", "predicted_resilience"):
        assert key in m
    assert m["steps"] == 3000 and m["dt"] == 0.05
    assert m["predicted_resilience"] == 1


def test_resolved_scenario_reproduces_metrics(linear_run, tmp_path):
    out = tmp_path / "again"
    assert main(["run", str(linear_run / "scenario.toml"), "--out", str(out), "--no-figures"]) == 0
    first = json.loads((linear_run / "metrics.json").read_text())
    second = json.loads((out / "metrics.json").read_text())
    assert first == second


def test_set_and_law_options(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "paper-linear", "--out", str(out), "--no-figures", "--law", "none",
                 "--set", "simulation.duration=5.0", "--set", "topology.comm_range=3.5"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["law"] == "none" and m["steps"] == 100
    assert "comm_range = 3.5" in (out / "scenario.toml").read_text()


@pytest.mark.parametrize("args, needle", [
    (["run", "paper-lineer"], "did you mean 'paper-linear'"),
    (["run", "paper-linear", "--law", "papr"], "did you mean 'paper'"),
    (["run", "paper-linear", "--set", "topology.comm_rang=2"], "did you mean 'comm_range'"),
    (["run", "paper-linear", "--set", "topology.comm_range=-1"], "topology.comm_range must be > 0"),
    (["run", "paper-linear", "--set", "simulation.dt=0.5", "--set", "sensing.sampling_period=0.5"], "formation.gain * simulation.dt must be <"),
    (["run", "paper-linear", "--set", "avoidance.protection_radius=1.5"], "protection_radius must be <"),
    (["run", "paper-linear", "--set", "nonsense"], "--set must be KEY=VALUE"),
    (["run", "paper-linear", "--set", "formation.adjacency=[[0,0,0,0,0],[0,0,0,0,0],[0,0,0,0,0],[0,0,0,0,0],[0,0,0,0,0]]"],
     "formation.adjacency must let the leader (agent 5) reach every agent along arcs of A; got no path to agents [1, 2, 3, 4]"),
    (["topology", "no-such-file.txt"], "INPUT must be"),
    (["swarm", "--agents", "1", "--obstacles", "3"], "--agents must be an integer >= 2; got 1"),
    (["swarm", "--agents", "20", "--obstacles", "3", "--seed", "-1"], "--seed must be an integer >= 0; got -1"),
    (["swarm", "--agents", "20", "--obstacles", "-1"], "--obstacles must be an integer >= 0; got -1"),
    (["swarm", "--agents", "20", "--obstacles", "2", "--duration", "0"], "--duration must be a finite number > 0 s; got 0.0"),
    (["swarm", "--agents", "20", "--obstacles", "2", "--set", "topology.comm_range=0"], "topology.comm_range must be > 0"),
    (["topology", "paper-linear", "--root", "9"], "root must be an agent number between 1 and 5"),
])
def test_bad_input_exits_2_with_one_line(args, needle, tmp_path):
    code, out, err = run_cli(*args)
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert needle in err


def test_scenarios_lists_builtins():
    code, out, _ = run_cli("scenarios")
    assert code == 0
    assert [line.split()[0] for line in out.splitlines()] == ["corridor", "doorway", "encounter", "paper-broken",
                                                              "paper-circular", "paper-linear", "two-formations"]


def test_topology_json_on_scenario():
    code, out, _ = run_cli("topology", "paper-broken", "--json")
    assert code == 0
    r = json.loads(out)
    for key in ("fixed_root_resilience", "any_root_resilience", "link_resilience", "undirected", "min_cut",
                "cut_off", "step_bound_gershgorin", "step_bound_spectral"):
        assert key in r
    # The leader (5) sends to agent 3 only: that arc alone cuts everyone off.
    assert r["fixed_root_resilience"] == 0 and r["min_cut"] == [[3, 5]] and r["cut_off"] == [1, 2, 3, 4]


def test_topology_matrix_file(tmp_path):
    # Directed 3-cycle 1 -> 2 -> 3 -> 1 (a_21 = a_32 = a_13 = 1), root 1: one arc cuts it;
    # with any root, one deletion leaves a Hamiltonian path (still a spanning tree), two do not.
    f = tmp_path / "cycle.txt"
    f.write_text("0 0 1\n1, 0, 0\n0 1 0\n")
    code, out, _ = run_cli("topology", str(f), "--json")
    assert code == 0
    r = json.loads(out)
    assert r["fixed_root_resilience"] == 0 and r["any_root_resilience"] == 1 and not r["undirected"]
    code, out, _ = run_cli("topology", str(f))
    assert code == 0 and "fixed-root resilience : 0" in out
    # Warnings are numbered from 1 as well: agent 1 hears agent 3 (a_13 = 1).
    assert "root 1 has in-neighbours [3]" in out


def test_topology_bad_matrix(tmp_path):
    f = tmp_path / "bad.txt"
    f.write_text("0 2\n1 0\n")
    code, _, err = run_cli("topology", str(f))
    assert code == 2 and "adjacency entries must be 0 or 1; got 2" in err


def test_audit_command():
    # The shares are those of tests/test_audit.py (seed 0): corrected 100 %, paper about 61.5 %.
    code, out, _ = run_cli("audit", "--samples", "4000", "--json")
    assert code == 0
    rows = {r["law"]: r for r in json.loads(out)}
    assert rows["corrected"]["share_increased"] == 1.0
    # the JSON rows are the audit's own (deterministic for the seed), not a band around them
    from reformation.studies.audit import approach_audit

    assert rows["paper"] == json.loads(json.dumps(approach_audit("paper", samples=4000, seed=0).as_row()))
    # about the 12307 / 20000 of test_audit: two binomial shares of 4,000 and 20,000 samples,
    # within 4 sd of their difference (sd at most that of independent samples; 4 sd = 0.034)
    p = 12307 / 20000
    assert abs(rows["paper"]["share_increased"] - p) < 4 * (p * (1 - p) * (1 / 4000 + 1 / 20000)) ** 0.5
    code, out, _ = run_cli("audit", "--samples", "4000")
    assert code == 0 and "counterexample (paper)" in out


def test_audit_closed_loop_command():
    code, out, _ = run_cli("audit", "--samples", "1000", "--laws", "corrected,none", "--closed-loop", "10", "--json")
    assert code == 0
    loop = {r["law"]: r for r in json.loads(out)["closed_loop"]}
    assert loop["none"]["encounters"] == 10
    # without avoidance the collisions are the drawn nominal ones (geometry, not simulation);
    # corrected's count is recorded (seed 0: none of the 10) and only guards against change
    assert loop["none"]["collided"] == loop["none"]["nominal_collided"] > loop["corrected"]["collided"] == 0


def test_compare_command_writes_tables(tmp_path):
    code, out, err = run_cli("compare", "paper", "--laws", "paper,none", "--seeds", "1",
                             "--set", "simulation.duration=5.0", "--out", str(tmp_path), "--no-figures")
    assert code == 0, err
    assert (tmp_path / "comparison.md").is_file() and (tmp_path / "comparison.csv").is_file()
    assert "| paper-linear | paper |" in out
    code, _, err = run_cli("compare", "papr")
    assert code == 2 and "did you mean 'paper'" in err


def test_swarm_command_writes_metrics_and_scenario(tmp_path):
    out = tmp_path / "swarm"
    assert main(["swarm", "--agents", "30", "--obstacles", "4", "--duration", "1", "--episodes", "2", "--out", str(out)]) == 0
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["agents"] == 30 and summary["obstacles"] == 4 and len(summary["episode_metrics"]) == 2
    assert summary["episode_metrics"][0]["steps"] == 20
    assert (out / "scenario.toml").read_text().startswith('name = "lattice-swarm-30x4"')


def test_written_files_get_the_usual_mode(tmp_path):
    import os

    from reformation.outputs.save import atomic_write_bytes
    atomic_write_bytes(tmp_path / "x.json", b"{}")
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "x.json").stat().st_mode & 0o777 == 0o666 & ~mask


def test_plugin_modules_are_imported_before_the_command(tmp_path):
    # a user's module that registers a law; the run names it with --law
    (tmp_path / "my_laws.py").write_text(
        "from dataclasses import dataclass\n"
        "import numpy as np\n"
        "import reformation as rf\n"
        "from reformation.avoidance.base import AvoidanceLaw\n"
        "@rf.register_law('still')\n"
        "@dataclass(frozen=True)\n"
        "class Still(AvoidanceLaw):\n"
        "    def __call__(self, agent_pos, nominal_vel, perception):\n"
        "        return np.zeros_like(agent_pos)\n")
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run([sys.executable, "-m", "reformation.cli", "--plugin", "my_laws", "run", "paper-linear",
                           "--law", "still", "--set", "simulation.duration=1.0", "--no-figures",
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["law"] == "still"
    proc = subprocess.run([sys.executable, "-m", "reformation.cli", "--plugin", "no_such_module", "scenarios"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.startswith("reformation: error: --plugin must name an importable module; got 'no_such_module'")
    assert proc.stderr.count("\n") == 1


# --- issue 14: what a new user hit ------------------------------------------------------------

def test_run_summary_shows_agent_contacts(tmp_path, capsys):
    # paper-linear: agents 1 and 3 come within 0.042 m at t = 0.2 s (metrics.json had it, the summary did not)
    assert main(["run", "paper-linear", "--set", "simulation.duration=1.0", "--no-figures", "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert re.search(r"\n  collisions \(obstacle / agent\) +0 / 1\n", out), out
    assert re.search(r"\n  min agent separation \[m\] +0\.042\n", out), out


def test_run_takes_law_parameters_as_compare_does(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "paper-linear", "--law", "orca:time_horizon=3", "--set", "simulation.duration=1.0",
                 "--no-figures", "--out", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["law"] == "orca"
    from reformation.config.scenario import load_scenario
    assert load_scenario(out / "scenario.toml").avoidance.params["time_horizon"] == 3


def test_law_names_are_suggested_whatever_their_case():
    for args in (["run", "paper-linear", "--law=APF"], ["swarm", "--agents", "9", "--obstacles", "1", "--law", "Orca"],
                 ["compare", "paper", "--laws", "paper,NONE"], ["audit", "--laws", "CORRECTED"]):
        code, _, err = run_cli(*args)
        assert code == 2 and err.count("\n") == 1, err
        assert "did you mean" in err and ("'apf'" in err or "'orca'" in err or "'none'" in err or "'corrected'" in err)


def test_an_empty_law_list_is_refused():
    for command in (["compare", "paper"], ["audit"]):
        code, _, err = run_cli(*command, "--laws", "")
        assert (code, err) == (2, "reformation: error: --laws must name at least one law; got ''\n")


def test_one_law_syntax_for_every_command():
    # a law's parameters follow it, commas and all: this is one law, not two
    code, out, err = run_cli("audit", "--laws", "paper:cross_sign=textbook,gain=0.4", "--samples", "200", "--json")
    assert code == 0, err
    rows = json.loads(out)
    assert len(rows) == 1 and "textbook" in rows[0]["law"] and "0.4" in rows[0]["law"]


def test_every_option_has_help_and_law_options_list_the_laws():
    import argparse

    from reformation.avoidance import law_names
    from reformation.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        for action in p._actions:
            assert action.help, f"reformation {name} {action.option_strings or action.dest} has no help"
            if "--law" in action.option_strings or "--laws" in action.option_strings:
                assert all(law in action.help for law in law_names()), (name, action.help)


def test_swarm_episodes_differ_and_are_summed_up(tmp_path, capsys):
    out = tmp_path / "w"
    assert main(["swarm", "--agents", "20", "--obstacles", "4", "--duration", "2", "--episodes", "3", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    summary = json.loads((out / "metrics.json").read_text())
    clearances = [m["min_clearance"] for m in summary["episode_metrics"]]
    assert len(set(clearances)) == 3                         # randomised by default: three different episodes
    assert summary["randomization"]["obstacle_position_std"] == 0.2
    assert "tolerated: None" not in text and "None" not in text
    assert "mean ± std over 3 episodes" in text
    assert re.search(r"min clearance \[m\] +[0-9.]+ ± [0-9.]+", text)
    assert text.count("== lattice-swarm-20x4 episode") == 3


def test_swarm_says_when_its_episodes_are_identical(tmp_path, capsys):
    assert main(["swarm", "--agents", "9", "--obstacles", "2", "--duration", "0.5", "--episodes", "7",
                 "--obstacle-position-std", "0", "--out", str(tmp_path / "w")]) == 0
    text = capsys.readouterr().out
    assert "the 7 episodes are identical" in text
    assert "episode 0 ==" not in text                        # above 5 episodes: the aggregate only


def test_swarm_scenario_file_is_one_row_per_point(tmp_path):
    from reformation.config.scenario import load_scenario
    from reformation.studies.swarm import lattice_swarm

    out = tmp_path / "w"
    assert main(["swarm", "--agents", "100", "--obstacles", "3", "--duration", "0.5", "--out", str(out)]) == 0
    text = (out / "scenario.toml").read_text()
    s = lattice_swarm(100, 3, duration=0.5)
    # positions and offsets: a row per agent; arcs: a row per arc; about a hundred lines besides
    assert len(text.splitlines()) < 2 * 100 + len(s.formation.arcs) + 120
    assert "    [2.0, 0.0],\n" in text
    assert load_scenario(out / "scenario.toml") == s


def test_resolved_scenarios_round_trip_in_the_compact_layout():
    import tomllib

    from reformation.config.scenario import builtin_names, load_scenario, parse_scenario
    from reformation.outputs.save import scenario_toml

    for name in builtin_names():
        s = load_scenario(name)
        text = scenario_toml(s)
        assert parse_scenario(tomllib.loads(text)) == s
        assert len(text.splitlines()) < 120, name


def test_audit_prints_the_three_shares_and_a_closed_loop_table():
    code, out, err = run_cli("audit", "--samples", "1000", "--laws", "paper,none", "--closed-loop", "5")
    assert code == 0, err
    shares = {}
    for line in out.splitlines():
        m = re.match(r"  (\S+) +([0-9.]+)% increase +([0-9.]+)% decrease +([0-9.]+)% unchanged$", line)
        if m:
            shares[m[1]] = [float(x) for x in m.groups()[1:]]
    assert set(shares) == {"paper", "none"}
    assert shares["none"] == [0.0, 0.0, 100.0]
    assert all(abs(sum(v) - 100.0) < 0.02 for v in shares.values())
    assert "share_collided" not in out and "mean_min_clearance" not in out     # no key=value dump
    header = next(line for line in out.splitlines() if line.lstrip().startswith("law") and "collided" in line)
    assert "min clearance" in header


def test_python_dash_m_reformation():
    proc = subprocess.run([sys.executable, "-m", "reformation", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.startswith("reformation ")


def test_counts_are_singular_when_one(tmp_path, capsys):
    assert main(["compare", "paper", "--laws", "none", "--seeds", "1", "--set", "simulation.duration=0.5"]) == 0
    assert "# compare paper: 1 law, 1 seed (base seed 0)" in capsys.readouterr().out
    assert main(["audit", "--samples", "1", "--laws", "none"]) == 0
    assert "(1 sample," in capsys.readouterr().out


def test_topology_report_counts_in_the_singular_where_one():
    proc = subprocess.run([sys.executable, "-m", "reformation.cli", "topology", "paper-broken"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "weakest cut           : 1 arc 5->3 cut off agents [1, 2, 3, 4]" in proc.stdout
    assert "1 arc-disjoint spanning arborescence from agent 5" in proc.stdout
    assert "(after any 0 arc deletions every agent" in proc.stdout
