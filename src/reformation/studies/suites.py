"""Suites of scenarios for comparing avoidance laws, generated reproducibly from a seed.

A suite is a list of ``(label, seed_index, scenario)``: ``label`` names the kind of
scenario (rows of a comparison table), ``seed_index`` runs from 0 to ``seeds - 1`` (the
replicates averaged over), and every ``scenario`` has gone through
:func:`reformation.config.scenario.parse_scenario`, so it is validated, including the
stability bound (all suites use ``dt = 0.05`` s and formation gain 1, as the built-ins).

Each ``(suite, label, seed_index)`` draws from its own generator,
``numpy.random.default_rng([seed, kind, seed_index])``, so a suite with more seeds
extends one with fewer (the first replicates are the same) and one replicate does not
change when another kind is added.

The generated suites (``encounters``, ``crowd``) set ``avoidance.law = "none"`` with no
parameters, so that switching the law (:func:`reformation.studies.compare.law_scenario`,
:func:`reformation.avoidance.switch_law`) carries nothing over and every law runs with
its own defaults (the ``paper`` law's defaults are the built-ins' values). The
``paper`` suite keeps the built-ins' avoidance tables, as ``reformation run --law``
does, so a law with a parameter of the same name (e.g. ``gain``) inherits the paper
law's value there.

Suites
------
``paper``
    The three built-in scenarios. They are deterministic (no sensing noise), so
    replicate 0 is the built-in exactly as shipped, and replicates ``k > 0`` add seeded
    Gaussian noise ``sensing.noise_std = 0.01`` m on the sampled obstacle positions
    (``simulation.seed`` drawn from the seed). With eq. (3) and ``t_s = 0.1`` s this is
    a velocity-estimate noise of about 0.14 m/s per axis, the size of the obstacles'
    own speed: a robustness check, not a small perturbation. The spread over seeds
    therefore mixes the noiseless run with noisy ones; with ``seeds=1`` it is 0.
``encounters``
    A leader and one follower (1.5 m behind it, feed-forward on, so the formation
    error converges to 0 while moving) meet one linear obstacle; three labels:
    ``head-on`` (obstacle against the heading), ``crossing`` (at 90 degrees, either
    side) and ``overtaking`` (same direction, 20-50 % of the pair's speed). The
    heading, the speeds and the signed miss distance at the leader (uniform in
    +-0.6 m, nominally; collision radius 0.2 m) are drawn. The heading is drawn
    because the paper's law is not rotation-invariant. Durations 40-110 s.
``crowd``
    The paper formation (positions, offsets, graph, leader motion and range of
    ``paper-linear``) crosses a field of 4-8 linear obstacles. Each obstacle is aimed
    at a point near the slot of a random agent at a random time while the leader
    moves (40-95 s), with a random direction and speed (0.05-0.2 m/s); obstacles that
    would come within 2 m of the formation while it settles (first 30 s) are drawn
    again. Duration 150 s, as ``paper-linear``.
"""

from __future__ import annotations

import math

import numpy as np

from reformation.config.scenario import (Scenario, builtin_names, load_scenario, parse_scenario, scenario_to_dict,
                                        with_overrides)
from reformation.config.validation import InputError, suggest

__all__ = ["suite_names", "make_suite", "scenario_suite", "suite_or_scenario", "PAPER_NOISE_STD"]

#: Sensing noise (m) of the ``paper`` suite's replicates with seed index > 0.
PAPER_NOISE_STD = 0.01

_ENCOUNTER_KINDS = ("head-on", "crossing", "overtaking")
#: The ``paper`` suite: the paper's three scenarios, in this order (their index seeds the
#: replicates, so other built-in scenarios neither join the suite nor shift its seeds).
PAPER_SCENARIOS = ("paper-broken", "paper-circular", "paper-linear")
_SUITE_IDS = {"paper": 1, "encounters": 2, "crowd": 3}


def suite_names() -> list[str]:
    """Names accepted by :func:`make_suite`."""
    return list(_SUITE_IDS)


def _rng(seed: int, kind: int, index: int) -> np.random.Generator:
    return np.random.default_rng([seed, kind, index])


def _sim_seed(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 2**31 - 1))


def _check_int(name: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise InputError(f"{name} must be an integer >= {low}; got {value!r}")
    return int(value)


def make_suite(name: str, *, seeds: int, seed: int = 0) -> list[tuple[str, int, Scenario]]:
    """The scenarios of suite ``name``: ``(label, seed_index, scenario)`` for every label and replicate.

    Parameters
    ----------
    name : str
        One of :func:`suite_names`: ``"paper"``, ``"encounters"``, ``"crowd"``.
    seeds : int
        Replicates per label (>= 1).
    seed : int, optional
        Base seed (>= 0); the same ``(name, seeds, seed)`` gives identical scenarios.

    Returns
    -------
    list of (str, int, Scenario)
        Label-major: all replicates of the first label, then of the next.

    Raises
    ------
    InputError
        For an unknown suite (with a suggestion) or a bad ``seeds`` / ``seed``.

    Examples
    --------
    >>> [(label, k) for label, k, _ in make_suite("encounters", seeds=1)]
    [('head-on', 0), ('crossing', 0), ('overtaking', 0)]
    """
    if name not in _SUITE_IDS:
        raise InputError(f"unknown suite {name!r}{suggest(str(name), _SUITE_IDS)} (suites: {', '.join(_SUITE_IDS)})")
    seeds = _check_int("seeds", seeds, 1)
    seed = _check_int("seed", seed, 0)
    if name == "paper":
        return [(label, k, _paper(label, seed, k)) for label in PAPER_SCENARIOS for k in range(seeds)]
    if name == "encounters":
        return [(label, k, _encounter(label, seed, k)) for label in _ENCOUNTER_KINDS for k in range(seeds)]
    return [("crowd", k, _crowd(seed, k)) for k in range(seeds)]


def scenario_suite(scenario: Scenario, *, seeds: int, seed: int = 0) -> list[tuple[str, int, Scenario]]:
    """A suite of one scenario (a built-in or the user's own): label ``scenario.name``.

    Replicate 0 is the scenario as given; replicate ``k > 0`` differs only in
    ``simulation.seed`` (drawn from ``default_rng([seed, 0, k])``), so the replicates of a
    scenario without runtime randomness (sensing noise, missed samples, packet loss) are
    the same run, with a spread of 0. For perturbed initial conditions, use a study
    (``reformation sweep``, ``[study.randomization]``) or ``run --episodes``.
    """
    seeds = _check_int("seeds", seeds, 1)
    seed = _check_int("seed", seed, 0)
    return [(scenario.name, k, scenario if k == 0 else
             with_overrides(scenario, {"simulation.seed": _sim_seed(_rng(seed, 0, k))})) for k in range(seeds)]


def suite_or_scenario(name: str, *, seeds: int, seed: int = 0) -> list[tuple[str, int, Scenario]]:
    """:func:`make_suite` for a suite name, else :func:`scenario_suite` of the built-in
    scenario or scenario file ``name``."""
    if name in _SUITE_IDS:
        return make_suite(name, seeds=seeds, seed=seed)
    try:
        if not isinstance(name, str) or not name.strip():
            raise InputError("unknown scenario")
        scenario = load_scenario(name)
    except InputError as exc:
        if str(exc).startswith("unknown scenario"):
            hint = suggest(str(name), [*_SUITE_IDS, *builtin_names()])
            raise InputError(f"unknown suite or scenario {name!r}{hint} (suites: {', '.join(_SUITE_IDS)}; "
                             f"scenarios: {', '.join(builtin_names())}; or a .toml path)") from None
        raise
    return scenario_suite(scenario, seeds=seeds, seed=seed)


# --- paper -----------------------------------------------------------------------------


def _paper(label: str, seed: int, index: int) -> Scenario:
    kind = _SUITE_IDS["paper"] * 100 + PAPER_SCENARIOS.index(label)
    sim_seed = _sim_seed(_rng(seed, kind, index))
    noise = PAPER_NOISE_STD if index > 0 else 0.0
    return load_scenario(label, {"sensing.noise_std": noise, "simulation.seed": sim_seed,
                                 "name": f"{label}-seed{index}"})


# --- encounters ------------------------------------------------------------------------

_PAIR_SPACING = 1.5       # m, follower behind the leader
_START_RANGE = 2.5        # m, leader-obstacle distance at t = 0 (detection radius 1 m)
_TAIL = 20.0              # s, after the obstacle has left both agents


def _rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _encounter(label: str, seed: int, index: int) -> Scenario:
    """Leader (agent 1) and follower (agent 2) meet one linear obstacle; geometry in the heading frame."""
    rng = _rng(seed, _SUITE_IDS["encounters"] * 100 + _ENCOUNTER_KINDS.index(label), index)
    heading = rng.uniform(0.0, 2.0 * math.pi)
    miss = rng.uniform(-0.6, 0.6)                    # signed miss distance at the leader, nominal motion
    if label == "head-on":
        s_a = rng.uniform(0.1, 0.2)
        v_o = np.array([-rng.uniform(0.05, 0.2), 0.0])
    elif label == "crossing":
        s_a = rng.uniform(0.1, 0.2)
        v_o = np.array([0.0, rng.choice([-1.0, 1.0]) * rng.uniform(0.05, 0.2)])
    else:
        s_a = rng.uniform(0.15, 0.25)
        v_o = np.array([s_a * rng.uniform(0.2, 0.5), 0.0])
    v_a = np.array([s_a, 0.0])
    V = v_a - v_o                                    # agent minus obstacle
    speed = float(np.linalg.norm(V))
    normal = np.array([-V[1], V[0]]) / speed
    t_c = _START_RANGE / speed                       # time of closest approach to the leader
    # obstacle minus leader: P(t) = P0 - V t with P(t_c) = miss * normal, |P0 - miss n| = START_RANGE
    obstacle0 = miss * normal + V * t_c
    duration = math.ceil(t_c + (_START_RANGE + _PAIR_SPACING) / speed + _TAIL)
    R = _rot(heading)
    leader0 = np.zeros(2)
    follower_slot = R @ np.array([-_PAIR_SPACING, 0.0])
    raw = {
        "name": f"encounter-{label}-seed{index}",
        "description": (f"{label} encounter: pair at {s_a:.3f} m/s, obstacle at {np.linalg.norm(v_o):.3f} m/s, "
                        f"nominal miss {miss:+.3f} m at the leader, heading {math.degrees(heading):.1f} deg"),
        "simulation": {"dt": 0.05, "duration": float(duration), "seed": _sim_seed(rng)},
        "agents": {"positions": [leader0.tolist(), follower_slot.tolist()],
                   "offsets": [[0.0, 0.0], follower_slot.tolist()], "leader": 1,
                   "collision_radius": 0.2},             # ORCA's agent radius, as in the built-ins
        #                        1  2   (a_21 = 1: the leader sends to the follower)
        "formation": {"gain": 1.0, "adjacency": [[0, 0], [1, 0]], "feedforward": True},
        "leader": {"motion": "constant_velocity", "velocity": (R @ v_a).tolist(), "start_time": 0.0},
        "sensing": {"detection_radius": 1.0, "sampling_period": 0.1, "mode": "estimate"},
        "avoidance": {"law": "none"},            # no parameters to carry over: see the module docstring
        "topology": {"comm_range": 3.0},
        "obstacles": [{"motion": "linear", "position": (R @ obstacle0).tolist(), "velocity": (R @ v_o).tolist(),
                       "collision_radius": 0.2}],
    }
    return parse_scenario(raw, source=raw["name"])


# --- crowd -----------------------------------------------------------------------------

_CROWD_BASE = "paper-linear"
_SETTLE_CLEAR = 2.0        # m: no obstacle this close to the formation during the first 30 s


def _crowd(seed: int, index: int) -> Scenario:
    rng = _rng(seed, _SUITE_IDS["crowd"] * 100, index)
    raw = scenario_to_dict(load_scenario(_CROWD_BASE))
    start = np.asarray(raw["agents"]["positions"], float)                   # (N, 2)
    offsets = np.asarray(raw["agents"]["offsets"], float)                   # (N, 2)
    lead = raw["leader"]
    lead0 = start[raw["agents"]["leader"] - 1]
    v_ref = np.asarray(lead["velocity"], float)
    goal = np.asarray(lead["goal"], float)
    t0 = lead["start_time"]
    t_goal = t0 + float(np.linalg.norm(goal - lead0) / np.linalg.norm(v_ref))

    def leader_at(t):
        return lead0 + v_ref * min(max(t - t0, 0.0), t_goal - t0)

    settle_t = np.linspace(0.0, t0, 61)
    near = np.vstack([start, lead0 + offsets])                             # starts and slots, (2N, 2)
    count = int(rng.integers(4, 9))
    obstacles = []
    while len(obstacles) < count:
        t_hit = rng.uniform(t0 + 10.0, min(t_goal - 5.0, 95.0))
        target = leader_at(t_hit) + offsets[rng.integers(len(offsets))] + rng.uniform(-0.5, 0.5, 2)
        angle = rng.uniform(0.0, 2.0 * math.pi)
        velocity = rng.uniform(0.05, 0.2) * np.array([math.cos(angle), math.sin(angle)])
        origin = target - velocity * t_hit
        path = origin + settle_t[:, None] * velocity                         # (T, 2)
        if np.linalg.norm(path[:, None] - near[None], axis=-1).min() < _SETTLE_CLEAR:
            continue
        obstacles.append({"motion": "linear", "position": origin.tolist(), "velocity": velocity.tolist(),
                          "collision_radius": 0.2})
    raw["name"] = f"crowd-seed{index}"
    raw["description"] = f"the paper formation crosses {count} linear obstacles (crowd suite, replicate {index})"
    raw["simulation"] = {**raw["simulation"], "seed": _sim_seed(rng)}
    raw["obstacles"] = obstacles
    raw["avoidance"] = {"law": "none"}           # no parameters to carry over: see the module docstring
    return parse_scenario(raw, source=raw["name"])
