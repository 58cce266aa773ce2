"""Issue 14, item 5: what a new user's first files get told.

An empty TOML got ``agents.positions must have shape (*, 2)`` (not that ``[agents]`` is
missing); a scenario without ``name`` was saved as ``results/unnamed``; a directory was
said not to exist; ``hex7.tml`` got no suggestion.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from reformation.config.scenario import load_scenario, parse_scenario, scenario_to_dict
from reformation.config.validation import InputError


def _message(fn, *args) -> str:
    with pytest.raises(InputError) as err:
        fn(*args)
    msg = str(err.value)
    assert "\n" not in msg, msg
    return msg


def _mine(folder, name="hex7.toml", *, keep_name=False):
    raw = scenario_to_dict(load_scenario("paper-linear"))
    if not keep_name:
        del raw["name"]
    path = folder / name
    import tomli_w

    path.write_text(tomli_w.dumps(raw))
    return path


def test_an_empty_file_says_agents_are_missing(tmp_path):
    path = tmp_path / "empty.toml"
    path.write_text("")
    assert _message(load_scenario, path) == ("[agents] is missing: a scenario needs agents.positions "
                                             "and agents.offsets")
    assert _message(parse_scenario, {}) == "[agents] is missing: a scenario needs agents.positions and agents.offsets"


@pytest.mark.parametrize("agents, missing", [
    ({"offsets": [[0.0, 0.0]]}, "agents.positions"),
    ({"positions": [[0.0, 0.0]]}, "agents.offsets"),
])
def test_a_missing_array_of_agents_is_named(agents, missing):
    assert _message(parse_scenario, {"agents": agents}) == (
        f"{missing} is missing: a scenario needs agents.positions and agents.offsets")


def test_a_file_without_a_name_is_named_after_the_file(tmp_path):
    assert load_scenario(_mine(tmp_path)).name == "hex7"
    assert load_scenario(_mine(tmp_path, "other.toml", keep_name=True)).name == "paper-linear"
    raw = scenario_to_dict(load_scenario("paper-linear"))
    del raw["name"]
    assert parse_scenario(raw).name == "unnamed"                 # built in Python: no file to name it


def test_a_directory_is_said_to_be_one(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    assert _message(load_scenario, folder) == (
        f"scenario path {str(folder)!r} is a directory, not a scenario file (it holds no .toml file)")
    one = _mine(folder)
    assert _message(load_scenario, folder) == (
        f"scenario path {str(folder)!r} is a directory, not a scenario file; did you mean {str(one)!r}?")
    _mine(folder, "other.toml")
    assert _message(load_scenario, folder) == (
        f"scenario path {str(folder)!r} is a directory, not a scenario file (it holds 2 .toml files: hex7.toml, other.toml)")


def test_a_near_file_name_is_suggested(tmp_path, monkeypatch):
    path = _mine(tmp_path)
    assert _message(load_scenario, tmp_path / "hex7.tml") == (
        f"scenario file {str(tmp_path / 'hex7.tml')!r} does not exist; did you mean {str(path)!r}?")
    assert _message(load_scenario, tmp_path / "nope.toml") == (
        f"scenario file {str(tmp_path / 'nope.toml')!r} does not exist")
    monkeypatch.chdir(tmp_path)
    assert _message(load_scenario, "hex7.tml") == "scenario file 'hex7.tml' does not exist; did you mean 'hex7.toml'?"
    assert _message(load_scenario, "hex7").startswith("unknown scenario 'hex7'; did you mean 'hex7.toml'?")
    assert _message(load_scenario, "paper-linaer").startswith("unknown scenario 'paper-linaer'; did you mean "
                                                              "'paper-linear'?")


def test_the_command_line_says_it_in_one_line(tmp_path):
    _mine(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "reformation.cli", "run", "hex7.tml", "--no-figures"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1
    assert "scenario file 'hex7.tml' does not exist; did you mean 'hex7.toml'?" in proc.stderr
