"""Fuzzing the command line: odd arguments, closed pipes. Every refusal is exit status 2 and
exactly one line on stderr (no traceback) and writes nothing; a closed stdout ends the
command quietly with 141 (128 + SIGPIPE, what a shell reports for a program SIGPIPE killed)."""

import io
import os
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from reformation.cli import main

SWARM = ["swarm", "--agents", "9", "--obstacles", "1", "--duration", "0.5"]


def one_error_line(err: str) -> str:
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith("reformation: error: ") and "Traceback" not in err, err
    return err[len("reformation: error: "):-1]


ODD = [
    # (arguments, a piece of the one line)
    ([], "the following arguments are required: command"),
    (["rnu"], "invalid choice: 'rnu'"),
    (["run"], "the following arguments are required: scenario"),
    (["run", ""], "SCENARIO must be a built-in name or a .toml path; got ''"),
    (["run", "paper-linear", "--out", ""], "--out must name a folder; got ''"),
    (["run", "paper-linear", "--bogus"], "unrecognized arguments: --bogus"),
    (["run", "paper-linear", "--set", ""], "--set must be KEY=VALUE"),
    (["run", "paper-linear", "--set", "nonsense"], "--set must be KEY=VALUE"),
    (["run", "paper-linear", "--set", "=3"], "--set must be KEY=VALUE"),
    (["run", "paper-linear", "--set", "simulation.duration=" + "9" * 5000], "--set simulation.duration must be a TOML value"),
    (["run", "paper-ünïcødé"], "unknown scenario 'paper-ünïcødé'"),
    (["run", "a" * 5000], "File name too long"),
    (["run", "a" * 5000 + ".toml"], "File name too long"),
    (["run", "paper-linear", "--law", ""], "--law must name a registered law"),
    (["run", "paper-linear", "--law", "APF"], "did you mean 'apf'"),
    (["run", "paper-linear", "--law", "paper:gain"], "--law parameter must be key=value; got 'gain'"),
    (["run", "paper-linear", "--law", ":gain=1"], "--law must name a registered law"),
    (["compare", "paper", "--laws", ""], "--laws must name at least one law; got ''"),
    (["compare", "paper", "--laws", " , "], "--laws must name at least one law; got ' , '"),
    (["compare", "paper", "--laws", "gain=0.4"], "--laws items must be NAME or NAME:key=value; got 'gain=0.4'"),
    (["compare", "paper", "--laws", "paper,ORCA"], "did you mean 'orca'"),
    (["compare", "paper", "--seeds", "-1"], "--seeds must be an integer >= 1; got -1"),
    (["compare", "paper", "--seeds", "abc"], "--seeds must be an integer >= 1; got 'abc'"),
    (["compare", "paper", "--seeds", "9" * 5000], "--seeds must be an integer >= 1; got '999"),
    (["compare", "paper", "--jobs", "0"], "--jobs must be an integer >= 1; got 0"),
    (["compare", "paper", "--seed", "-2"], "--seed must be an integer >= 0; got -2"),
    (["compare", ""], "unknown suite or scenario ''"),
    (["audit", "--samples", "-5"], "--samples must be an integer >= 1; got -5"),
    (["audit", "--samples", "0"], "--samples must be an integer >= 1; got 0"),
    (["audit", "--counterexamples", "-1"], "--counterexamples must be an integer >= 0; got -1"),
    (["audit", "--closed-loop", "-2"], "--closed-loop must be an integer >= 0; got -2"),
    (["audit", "--laws", ""], "--laws must name at least one law; got ''"),
    (["audit", "--laws", "Paper"], "did you mean 'paper'"),
    (["swarm", "--agents", "-3", "--obstacles", "1"], "--agents must be an integer >= 2; got -3"),
    (["swarm", "--agents", "ten", "--obstacles", "1"], "--agents must be an integer >= 2; got 'ten'"),
    (["swarm", "--agents", "9"], "the following arguments are required: --obstacles"),
    ([*SWARM, "--duration", "nan"], "--duration must be a finite number > 0 s; got nan"),
    ([*SWARM, "--duration", "inf"], "--duration must be a finite number > 0 s; got inf"),
    ([*SWARM, "--duration", "-1"], "--duration must be a finite number > 0 s; got -1.0"),
    ([*SWARM, "--episodes", "-1"], "--episodes must be an integer >= 1; got -1"),
    ([*SWARM, "--obstacle-position-std", "-0.1"], "--obstacle-position-std must be a finite number >= 0 m; got -0.1"),
    ([*SWARM, "--law", "Cbf"], "did you mean 'cbf'"),
    (["topology", ""], "INPUT must be a built-in scenario, a .toml scenario or an adjacency matrix file; got ''"),
    (["topology", "paper-linear", "--root", "x"], "--root must be an integer; got 'x'"),
    (["--plugin", "", "scenarios"], "--plugin must name an importable module; got ''"),
]


@pytest.mark.parametrize("args, needle", ODD, ids=[" ".join(a)[:40] or "(none)" for a, _ in ODD])
def test_odd_arguments_get_one_line_and_status_2(args, needle, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    captured = capsys.readouterr()
    assert needle in one_error_line(captured.err)
    assert captured.out == ""
    assert list(tmp_path.iterdir()) == []                    # no results/ folder, no staging


def test_a_very_long_value_is_cut_in_the_message(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "paper-linear", "--law", "x" * 100_000]) == 2
    assert len(one_error_line(capsys.readouterr().err)) < 2000


def test_undecodable_bytes_on_the_command_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "reformation.cli", "run", b"paper-\xff"], cwd=tmp_path,
                          capture_output=True)
    assert proc.returncode == 2
    assert b"unknown scenario" in proc.stderr and proc.stderr.count(b"\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_reading_a_file_that_cannot_be_read(capsys):
    # /proc/self/mem exists and is a file, but read() fails (EIO): an OSError, one line
    assert main(["topology", "/proc/self/mem"]) == 2
    assert "/proc/self/mem" in one_error_line(capsys.readouterr().err)


# simulation.dt is left out: a tiny valid dt (1e-6) makes 100,000 steps of a 0.1 s run, a slow
# test and no new case (its rules are tested in tests/test_scenario_validation.py).
KEYS = ["simulation.record_every", "simulation.seed", "topology.comm_range", "avoidance.law", "sensing.noise_std",
        "agents.positions", "obstacles.0.velocity", "obstacles.0.motion", "faults.delay_steps", "name", "nosuch.key"]
text = st.text(alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=30)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(KEYS), value=st.one_of(text, st.integers(-10 ** 6, 10 ** 6).map(str),
                                                   st.floats().map(repr)))
def test_any_set_value_runs_or_is_refused_in_one_line(key, value, tmp_path_factory, capsys):
    out = tmp_path_factory.mktemp("fuzz") / "o"
    capsys.readouterr()
    code = main(["run", "paper-linear", "--no-figures", "--out", str(out), "--set", "simulation.duration=0.1",
                 "--set", f"{key}={value}"])
    err = capsys.readouterr().err
    if code == 0:
        assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "scenario.toml", "trajectory.npz"]
    else:
        assert code == 2
        one_error_line(err)
        assert not out.exists() and list(out.parent.iterdir()) == []


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(option=st.sampled_from(["--agents", "--obstacles", "--episodes", "--seed", "--duration", "--position-std",
                               "--obstacle-position-std", "--obstacle-velocity-std", "--law"]),
       value=st.one_of(text, st.integers(-5, 12).map(str), st.floats(-1, 3).map(repr)))
def test_any_swarm_option_runs_or_is_refused_in_one_line(option, value, tmp_path_factory):
    out = tmp_path_factory.mktemp("swarm") / "o"
    args = ["--agents", "9", "--obstacles", "1", "--duration", "0.2", "--no-figures"]   # figures: tests/test_figures_formats.py
    err = io.StringIO()
    with redirect_stderr(err), redirect_stdout(io.StringIO()):
        code = main(["swarm", *args, f"{option}={value}", "--out", str(out)])
    if code == 0:
        assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "scenario.toml"]
    else:
        assert code == 2
        one_error_line(err.getvalue())
        assert not out.exists() and list(out.parent.iterdir()) == []


# --- closed pipes ---------------------------------------------------------------------------

def run_into_closed_pipe(*args, cwd=None):
    """``reformation ARGS | head -0``, made certain: the read end is closed before it starts."""
    r, w = os.pipe()
    os.close(r)
    try:
        proc = subprocess.run([sys.executable, "-m", "reformation.cli", *args], stdout=w, stderr=subprocess.PIPE,
                              text=True, cwd=cwd)
    finally:
        os.close(w)
    return proc.returncode, proc.stderr


@pytest.mark.parametrize("args", [
    ["scenarios"],
    ["topology", "paper-broken"],
    ["topology", "paper-broken", "--json"],
    ["audit", "--samples", "200"],
    ["--help"],
    ["run", "--help"],
])
def test_a_closed_stdout_ends_quietly_with_141(args):
    code, err = run_into_closed_pipe(*args)
    assert code == 141
    assert err == ""


def test_a_run_into_a_closed_pipe_still_leaves_its_whole_folder(tmp_path):
    code, err = run_into_closed_pipe("run", "paper-linear", "--set", "simulation.duration=1.0", "--no-figures",
                                     "--out", "o", cwd=tmp_path)
    assert (code, err) == (141, "")
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["metrics.json", "scenario.toml", "trajectory.npz"]


def test_head_on_a_long_topology_report(tmp_path):
    # the case: `reformation topology g.txt | head -2` on a graph whose report fills the pipe
    n = 60
    rows = [" ".join("1" if (i != j and abs(i - j) <= 2) else "0" for j in range(n)) for i in range(n)]
    (tmp_path / "g.txt").write_text("\n".join(rows) + "\n")
    proc = subprocess.Popen([sys.executable, "-m", "reformation.cli", "topology", "g.txt"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    head = subprocess.run(["head", "-2"], stdin=proc.stdout, capture_output=True)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert head.stdout.count(b"\n") == 2
    assert proc.returncode in (0, 141) and "Traceback" not in err and err == ""


# --- the compact TOML of scenario.toml ---------------------------------------------------------

finite = st.floats(allow_nan=False) | st.integers(-2 ** 63, 2 ** 63 - 1) | st.booleans()
rows = st.lists(st.lists(finite, min_size=0, max_size=4), max_size=30)
tables = st.dictionaries(st.text(min_size=1, max_size=8), st.one_of(finite, st.text(max_size=10), rows,
                                                                    st.lists(finite, max_size=60)), max_size=5)


@settings(max_examples=200, deadline=None)
@given(raw=st.dictionaries(st.text(min_size=1, max_size=8), tables, max_size=4))
def test_the_compact_toml_reads_back_exactly(raw):
    import tomllib

    from reformation.core.files import toml_text

    assert tomllib.loads(toml_text(raw)) == raw
