"""Output folders of the commands: checked before anything is computed, written whole or not
at all (a staging folder moved into place), replacing only what reformation wrote; an
interrupted command (SIGINT, SIGTERM) says one line, exits 130 and leaves nothing behind."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from reformation.cli import main

RUN_FILES = {"metrics.json", "trajectory.npz", "scenario.toml"}
FIGURES = {"snapshots.png", "formation_error.png", "formation_error_xy.png", "links.png", "clearance.png"}
LONG = "simulation.duration=100000"          # two million steps: never reached in a test


def one_error_line(err: str) -> str:
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith("reformation: error: ") and "Traceback" not in err, err
    return err[len("reformation: error: "):-1]


def entries(folder):
    """Every name under ``folder``, hidden ones included, relative."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.fixture
def no_compute(monkeypatch):
    """Any simulation fails the test: the path checks must come first."""
    def boom(*a, **k):
        raise AssertionError("computed before the output folder was checked")

    import reformation.sim
    import reformation.studies.compare
    import reformation.studies.episodes
    monkeypatch.setattr(reformation.sim, "simulate", boom)
    monkeypatch.setattr(reformation.studies.compare, "compare_runs", boom)
    monkeypatch.setattr(reformation.studies.episodes, "simulate_episodes", boom)


COMMANDS = {
    "run": ["run", "paper-linear", "--no-figures", "--set", LONG],
    "run-two": ["run", "paper-linear", "paper-broken", "--no-figures", "--set", LONG],
    "compare": ["compare", "paper", "--laws", "none", "--seeds", "1", "--no-figures", "--set", LONG],
    "swarm": ["swarm", "--agents", "20", "--obstacles", "2", "--duration", "100000"],
}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_an_output_path_that_is_a_file_is_refused_before_computing(command, tmp_path, monkeypatch, capsys, no_compute):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.txt").write_text("mine\n")
    assert main([*COMMANDS[command], "--out", "x.txt"]) == 2
    assert one_error_line(capsys.readouterr().err) == "--out must be a folder; got 'x.txt', a file"
    assert entries(tmp_path) == ["x.txt"] and (tmp_path / "x.txt").read_text() == "mine\n"


@pytest.mark.parametrize("command", list(COMMANDS))
def test_an_output_path_under_a_file_is_refused_before_computing(command, tmp_path, monkeypatch, capsys, no_compute):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.txt").write_text("mine\n")
    assert main([*COMMANDS[command], "--out", "x.txt/sub"]) == 2
    assert one_error_line(capsys.readouterr().err) == "--out must be a folder; got 'x.txt/sub', inside the file 'x.txt'"
    assert entries(tmp_path) == ["x.txt"]


@pytest.mark.parametrize("command", ["run", "compare", "swarm"])
def test_an_unwritable_output_path_is_refused_before_computing(command, tmp_path, monkeypatch, capsys, no_compute):
    # the tests run as root, whom chmod does not stop: /proc takes no new folders
    monkeypatch.chdir(tmp_path)
    assert main([*COMMANDS[command], "--out", "/proc/reformation-test/out"]) == 2
    msg = one_error_line(capsys.readouterr().err)
    assert msg.startswith("--out must be a folder reformation can write; got '/proc/reformation-test/out' (")
    assert not os.path.exists("/proc/reformation-test") and entries(tmp_path) == []


def test_run_without_out_checks_every_default_folder_first(tmp_path, monkeypatch, capsys, no_compute):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "paper-broken").write_text("a file where a run's folder goes\n")
    assert main(["run", "paper-linear", "paper-broken", "--no-figures"]) == 2
    assert one_error_line(capsys.readouterr().err) == (
        "--out must be a folder; got 'results/paper-broken', a file")
    assert entries(tmp_path) == ["results", "results/paper-broken"]


def test_two_scenarios_of_one_name_are_refused(tmp_path, capsys, no_compute):
    assert main(["run", "paper-linear", "paper-linear", "--no-figures", "--out", str(tmp_path / "o")]) == 2
    assert "would write to the same folder" in one_error_line(capsys.readouterr().err)
    assert entries(tmp_path) == []


def test_a_rerun_without_figures_leaves_only_its_own_files(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "paper-linear", "--set", "simulation.duration=2.0", "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == RUN_FILES | FIGURES
    assert main(["run", "paper-linear", "--set", "simulation.duration=1.0", "--no-figures", "--out", str(out)]) == 0
    assert entries(out) == sorted(RUN_FILES)                       # the old PNGs are gone, no staging left
    assert json.loads((out / "metrics.json").read_text())["steps"] == 20
    assert entries(tmp_path) == ["o"] + [f"o/{n}" for n in sorted(RUN_FILES)]


def test_a_folder_reformation_did_not_write_is_left_alone(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me\n")
    assert main(["run", "paper-linear", "--set", "simulation.duration=1.0", "--no-figures", "--out", str(out)]) == 2
    msg = one_error_line(capsys.readouterr().err)
    assert msg.startswith(f"--out must be a new or empty folder, or one reformation wrote; got '{out}', which holds 'notes.txt'")
    assert entries(tmp_path) == ["mine", "mine/notes.txt"] and (out / "notes.txt").read_text() == "keep me\n"


def test_a_run_folder_with_a_file_of_the_user_is_left_alone(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", "paper-linear", "--set", "simulation.duration=1.0", "--no-figures", "--out", str(out)]) == 0
    (out / "notes.txt").write_text("keep me\n")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["run", "paper-linear", "--set", "simulation.duration=2.0", "--no-figures", "--out", str(out)]) == 2
    msg = one_error_line(capsys.readouterr().err)
    assert "which also holds 'notes.txt'" in msg
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_an_empty_folder_and_the_current_folder_take_a_run(tmp_path, monkeypatch):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["run", "paper-linear", "--set", "simulation.duration=1.0", "--no-figures", "--out", str(empty)]) == 0
    assert entries(empty) == sorted(RUN_FILES)
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    assert main(["run", "paper-linear", "--set", "simulation.duration=1.0", "--no-figures", "--out", "."]) == 0
    assert entries(here) == sorted(RUN_FILES) and os.getcwd() == str(here)


def test_compare_and_swarm_replace_their_own_previous_output(tmp_path):
    out = tmp_path / "c"
    args = ["compare", "paper", "--laws", "none", "--seeds", "1", "--set", "simulation.duration=1.0", "--out", str(out)]
    assert main(args) == 0
    assert {"comparison.md", "comparison.csv"} < {p.name for p in out.iterdir()}     # and its bar charts
    assert main([*args, "--no-figures"]) == 0
    assert entries(out) == ["comparison.csv", "comparison.md"]
    w = tmp_path / "w"
    args = ["swarm", "--agents", "9", "--obstacles", "1", "--duration", "0.5", "--out", str(w)]
    assert main(args) == 0 and main(args) == 0
    assert entries(w) == sorted(["metrics.json", "scenario.toml", *FIGURES])
    assert main([*args, "--no-figures"]) == 0                      # the rerun without figures removes the old ones
    assert entries(w) == ["metrics.json", "scenario.toml"]


def test_every_file_a_run_writes_is_known_as_reformation_s(tmp_path):
    # the rule that lets a folder be replaced lists the names reformation writes: a new
    # output file must be added there (reformation.outputs.save.OUTPUT_FILES)
    from reformation.outputs.save import is_output_file

    out = tmp_path / "o"
    assert main(["run", "paper-broken", "--set", "simulation.duration=2.0", "--out", str(out)]) == 0
    assert all(is_output_file(p.name) for p in out.iterdir())
    c = tmp_path / "c"
    assert main(["compare", "paper", "--laws", "none", "--seeds", "1", "--set", "simulation.duration=1.0",
                 "--out", str(c)]) == 0
    assert all(is_output_file(p.name) for p in c.iterdir())


# --- interrupted commands ---------------------------------------------------------------------

def _interrupt(args, cwd, sig, *, wait_for):
    """Start ``reformation ARGS``, wait until its staging folder exists under ``wait_for`` (it
    is computing then; at most 20 s), let it compute 0.3 s more, send ``sig``."""
    proc = subprocess.Popen([sys.executable, "-m", "reformation.cli", *args], cwd=cwd, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    with _killed_at_exit(proc):
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and proc.poll() is None and not list(wait_for.rglob("*.partial-*")):
            time.sleep(0.05)
        time.sleep(0.3)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    return proc.returncode, out, err


@contextlib.contextmanager
def _killed_at_exit(proc):
    """Kill ``proc`` if it still runs when the block ends (a failed assertion, a timeout): the
    interrupted commands run for 1e5 simulated seconds and would go on after the test."""
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("command", ["run", "compare", "swarm"])
def test_an_interrupted_command_leaves_nothing(command, sig, tmp_path):
    code, _, err = _interrupt([*COMMANDS[command], "--out", "X"], tmp_path, sig, wait_for=tmp_path)
    assert code == 130, err                       # what the process said, if it ended otherwise
    assert err == "reformation: interrupted\n"
    assert entries(tmp_path) == []                # neither X nor a staging folder


@pytest.mark.parametrize("plugin, code, err", [
    ("exec('raise KeyboardInterrupt')\n", 130, "reformation: interrupted\n"),
    ("try:\n    exec('raise KeyboardInterrupt')\nexcept KeyboardInterrupt:\n    pass\n", 0, ""),
])
def test_an_interrupt_inside_an_exec_of_a_string_keeps_the_commands_status(tmp_path, plugin, code, err):
    """The interrupt tests' flake, made certain: CPython records a KeyboardInterrupt that
    leaves an ``exec`` of a string (dataclasses build their methods so, while a module
    imports) as unhandled, and ``python -m`` then ends the process with SIGINT's status (-2)
    even where the command caught it and returned its own. A SIGTERM that lands while
    ``compare`` imports Dask hit this about one time in five. Here a plugin module raises the
    interrupt inside such an exec at import (the command's own handler then takes it), or
    raises and catches it there (the command then runs as if nothing happened)."""
    (tmp_path / "in_exec.py").write_text(plugin)
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run([sys.executable, "-m", "reformation.cli", "--plugin", "in_exec", "scenarios"],
                          capture_output=True, text=True, env=env, cwd=tmp_path)
    assert (proc.returncode, proc.stderr) == (code, err)


def test_an_interrupted_run_into_a_previous_run_leaves_that_run_as_it_was(tmp_path):
    out = tmp_path / "X"
    assert main(["run", "paper-linear", "--set", "simulation.duration=1.0", "--no-figures", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    code, _, err = _interrupt([*COMMANDS["run"], "--out", "X"], tmp_path, signal.SIGINT, wait_for=out)
    assert (code, err) == (130, "reformation: interrupted\n")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert entries(tmp_path) == ["X"] + [f"X/{n}" for n in sorted(before)]


def test_an_interrupt_between_two_runs_keeps_the_finished_one(tmp_path):
    # paper-linear (3000 steps) finishes and is moved into place; the long second run is cut
    from reformation.config.scenario import dumps, load_scenario

    (tmp_path / "long.toml").write_text(dumps(load_scenario("paper-broken", {"name": "long", "simulation.duration": 1e5})))
    proc = subprocess.Popen([sys.executable, "-m", "reformation.cli", "run", "paper-linear", "long.toml",
                             "--no-figures", "--out", "S"], cwd=tmp_path, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    with _killed_at_exit(proc):
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None and not (tmp_path / "S" / "paper-linear").exists():
            time.sleep(0.05)
        time.sleep(0.3)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    assert (proc.returncode, err) == (130, "reformation: interrupted\n")
    assert entries(tmp_path) == sorted(["long.toml", "S", "S/paper-linear"] + [f"S/paper-linear/{n}" for n in RUN_FILES])
