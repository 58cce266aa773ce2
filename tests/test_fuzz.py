"""Fuzzing the boundary: every bad input gets a one-line InputError naming the field
(exit status 2 on the command line), and random valid scenarios never crash, never
produce NaN and never admit a link outside A."""

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from reformation.avoidance import law_names
from reformation.config.scenario import load_scenario, parse_scenario, scenario_to_dict
from reformation.sim import build_model, simulate
from reformation.core.links import dense_adjacency
from reformation.config.validation import InputError

BASE = scenario_to_dict(load_scenario("paper-linear"))
FIELDS = [(sec, key) for sec, table in BASE.items() if isinstance(table, dict) for key in table] + \
         [("obstacles", key) for key in BASE["obstacles"][0]]

junk = st.one_of(
    st.just(math.nan), st.just(math.inf), st.just(-math.inf), st.just(-1.0), st.just(0.0), st.just(0),
    st.just(-7), st.just(10 ** 18), st.just(True), st.just(""), st.just("papr"), st.just([]),
    st.just([[1.0, 2.0, 3.0]]), st.just([1.0]), st.just({"x": 1}), st.just([[0, 1], [1, 0]]),
    st.just([["a", "b"]]), st.just([[math.nan, 0.0]]), st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-10, 10), st.text(max_size=5),
)


def _mutate(section, key, value):
    raw = {k: (dict(v) if isinstance(v, dict) else [dict(o) for o in v] if isinstance(v, list) else v)
           for k, v in BASE.items()}
    if section == "obstacles":
        raw["obstacles"][0][key] = value
    else:
        raw[section][key] = value
    return raw


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(field=st.sampled_from(FIELDS), value=junk)
def test_mutated_scenario_is_refused_cleanly_or_runs(field, value):
    section, key = field
    try:
        s = parse_scenario(_mutate(section, key, value))
        build_model(s)                        # the graph checks run once, when the model is built
    except InputError as exc:
        msg = str(exc)
        assert "\n" not in msg
        assert section in msg or key in msg, msg
        return
    # Accepted: it must run. Keep it short whatever duration was drawn.
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, duration=20 * s.simulation.dt))
    r = simulate(s, record=True)
    assert np.isfinite(r.trajectory["positions"]).all()
    assert r.metrics["extra_links"] == 0


@st.composite
def valid_scenarios(draw):
    n = draw(st.integers(1, 6))
    leader = draw(st.integers(0, n - 1))
    coord = st.floats(-5, 5, allow_nan=False)
    positions = [[draw(coord), draw(coord)] for _ in range(n)]
    offsets = [[draw(coord) / 2, draw(coord) / 2] for _ in range(n)]
    offsets[leader] = [0.0, 0.0]
    A = np.zeros((n, n), int)
    order = [leader] + [i for i in range(n) if i != leader]
    for k in range(1, n):                       # a random tree from the leader: everyone reachable
        parent = order[draw(st.integers(0, k - 1))]
        A[order[k], parent] = 1
    for _ in range(draw(st.integers(0, 2 * n))):
        i, j = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
        if i != j and i != leader:
            A[i, j] = 1
    dmax = max(A.sum(axis=1).max(), 1)
    receiver, sender = np.nonzero(A)            # R_c at least the longest desired link of A
    slots = np.asarray(offsets, float)
    longest = float(np.linalg.norm(slots[receiver] - slots[sender], axis=1).max(initial=0.0))
    obstacles = []
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.sampled_from(["static", "linear", "circular", "waypoints"]))
        o = {"motion": kind}
        if kind != "circular":                  # a circle has a center, no position
            o["position"] = [draw(coord), draw(coord)]
        if kind == "linear":
            o["velocity"] = [draw(st.floats(-1, 1)), draw(st.floats(-1, 1))]
        if kind == "circular":
            o.update(center=[draw(coord), draw(coord)], radius=draw(st.floats(0, 2)))
        if kind == "waypoints":
            o.update(waypoints=[[draw(coord), draw(coord)]], speed=draw(st.floats(0.01, 1)))
        obstacles.append(o)
    raw = {
        "simulation": {"dt": 0.05, "duration": 5.0, "seed": draw(st.integers(0, 2 ** 31))},
        "agents": {"positions": positions, "offsets": offsets, "leader": leader + 1},
        "formation": {"gain": draw(st.floats(0.1, 0.9)) / (0.05 * dmax), "adjacency": A.tolist()},
        "sensing": {"mode": draw(st.sampled_from(["estimate", "oracle"])), "noise_std": draw(st.sampled_from([0.0, 0.05]))},
        "avoidance": {"law": draw(st.sampled_from([x for x in law_names()]))},
        "topology": {"comm_range": max(draw(st.floats(0.5, 10)), longest)},
        "faults": {"loss_model": draw(st.sampled_from(["none", "bernoulli", "gilbert_elliott"])),
                   "loss_probability": draw(st.floats(0, 1)), "on_loss": draw(st.sampled_from(["drop", "hold"])),
                   "delay_steps": draw(st.integers(0, 3))},
        "obstacles": obstacles,
    }
    return raw


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(raw=valid_scenarios())
def test_random_valid_scenarios_run_clean(raw):
    s = parse_scenario(raw)
    r = simulate(s)
    assert np.isfinite(r.trajectory["positions"]).all()
    A = s.formation.matrix
    up = r.trajectory["up"]
    up = up.reshape(up.shape[0] * up.shape[1], up.shape[2])
    assert np.all(dense_adjacency(up, r.trajectory["arcs"], A.shape[0]) <= A[None])
    assert r.metrics["extra_links"] == 0


@pytest.mark.parametrize("text, needle", [
    ("[simulation\ndt = 0.1", "is not valid TOML"),
    ("[simulation]\ndt = nan", "simulation.dt must be a finite number; got nan"),
    ("[simulation]\ndt = -0.1", "simulation.dt must be > 0; got -0.1"),
    ("[topology]\ncomm_range = 0", "topology.comm_range must be > 0; got 0"),
    ("[sensing]\ndetection_radius = 0.5", "avoidance.protection_radius must be < sensing.detection_radius"),
    ("[formation]\nadjacency = [[0, 1], [1, 0]]", "formation.adjacency must be 5 x 5"),
    ("[formation]\nadjacency = [[0,1,1,1,1],[1,0,0,1,0],[1,0,0,1,1],[1,1,1,0,0],[0,0,0,0,2]]", "must be 0 or 1"),
    ("[agents]\nleader = 6", "agents.leader must be between 1 and 5; got 6"),
    ("[simulatoin]\ndt = 0.1", "did you mean 'simulation'"),
    ("[faults]\nloss_probability = inf", "faults.loss_probability must be a finite number; got inf"),
    ("[[failures]]\nagent = 0", "failures[0].agent must be >= 1; got 0"),
    ("[faults]\ndelay_steps = 1000000000000000000", "faults.delay_steps must be <= 100000"),
    ("[faults]\ndelay_steps = 5000", "faults.delay_steps must be <= the number of steps (3000); got 5000"),
])
def test_bad_files_exit_2_with_one_line(tmp_path, text, needle):
    # Start from the built-in file and overwrite (TOML tables can't repeat: rewrite the table).
    import tomllib, tomli_w
    raw = scenario_to_dict(load_scenario("paper-linear"))
    try:
        patch = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        body = text
    else:
        for key, value in patch.items():
            if isinstance(value, dict):
                raw.setdefault(key, {}).update(value)
            else:
                raw[key] = value
        body = tomli_w.dumps(raw)
    f = tmp_path / "s.toml"
    f.write_text(body)
    proc = subprocess.run([sys.executable, "-m", "reformation.cli", "run", str(f), "--no-figures",
                           "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert needle in proc.stderr
    assert not (tmp_path / "o").exists()


def test_interrupted_write_leaves_nothing_half_written(tmp_path, monkeypatch):
    from reformation.core import files
    from reformation.outputs.save import save_run

    r = simulate(load_scenario("paper-linear", {"simulation.duration": 1.0}))
    calls = []

    def boom(src, dst):
        calls.append(dst)
        raise KeyboardInterrupt

    monkeypatch.setattr(files.os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        save_run(r, tmp_path)
    assert calls and list(tmp_path.iterdir()) == []
