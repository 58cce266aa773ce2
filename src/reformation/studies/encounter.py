"""Encounter geometry as study axes: ``[study.encounter]`` places an obstacle so that it meets
an agent with a given approach angle, speed ratio and miss distance.

The agent's *reference* at the encounter time ``t_c`` is where the formation asks it to be,
``q = p_ref(t_c) + Delta_i - Delta_leader``, moving at ``v = v_ref(t_c)`` (the leader's
reference, eq. 10). The obstacle moves in a straight line at constant velocity

* ``v_o = speed_ratio |v| R(approach_angle) v / |v|``: ``approach_angle`` (degrees) is the
  direction of the obstacle's velocity measured from the agent's, counter-clockwise: 0 is an
  obstacle going the same way (overtaking when ``speed_ratio > 1``, being overtaken below),
  180 head-on, 90 crossing from the agent's right to its left;
* relative velocity ``w = v_o - v`` (the obstacle seen from the agent), ``|w|`` the
  *relative speed* (a column of its own, ``encounter.relative_speed``);
* at ``t_c`` it is at ``q + miss_distance n``, ``n`` the unit normal to the left of ``w``:
  without avoidance the two pass at ``|miss_distance|`` at ``t_c`` (the closest approach of
  the reference motions), the obstacle on the left of its relative path for
  ``miss_distance > 0``. Its track is ``linear`` from ``t = 0``.

So the three axes are the encounter's geometry, and the agent's actual motion (its
avoidance, its formation) is what the study measures.
"""

from __future__ import annotations

import math

import numpy as np

from reformation.config.scenario import Scenario
from reformation.config.validation import InputError

__all__ = ["AXES", "OPTIONS", "parse_encounter", "encounter_overrides", "RELATIVE_SPEED"]

#: The design axes of ``[study.encounter]``: each a value or a list of values.
AXES = ("approach_angle", "speed_ratio", "miss_distance")
#: Its options: which obstacle (1-based, default 1), which agent (1-based, default the leader)
#: and the encounter time ``t_c`` in s (default: half the run).
OPTIONS = ("obstacle", "agent", "time")
#: The derived column: the relative speed ``|v_o - v|`` of the cell, m/s.
RELATIVE_SPEED = "encounter.relative_speed"


def _fail(key: str, constraint: str, value) -> InputError:
    return InputError(f"study.encounter.{key} must be {constraint}; got {value!r}")


def _number(key, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _fail(key, "a finite number", value)
    return float(value)


def parse_encounter(table, scenario: Scenario) -> tuple[dict, dict]:
    """``(options, axes)`` of a ``[study.encounter]`` table: ``axes`` maps
    ``encounter.<axis>`` to its tuple of values (a single value is a list of one)."""
    if not isinstance(table, dict):
        raise InputError(f"study.encounter must be a table of {', '.join(AXES + OPTIONS)}; got {table!r}")
    unknown = [k for k in table if k not in AXES + OPTIONS]
    if unknown:
        raise InputError(f"unknown key 'study.encounter.{unknown[0]}' (valid: {', '.join(AXES + OPTIONS)})")
    missing = [k for k in AXES if k not in table]
    if missing:
        raise InputError(f"study.encounter.{missing[0]} must be given (the encounter's {', '.join(AXES)})")
    n_obs, n_agents = len(scenario.obstacles), scenario.agents.count
    obstacle = table.get("obstacle", 1)
    if isinstance(obstacle, bool) or not isinstance(obstacle, int) or not 1 <= obstacle <= n_obs:
        raise _fail("obstacle", f"an obstacle number from 1 to {n_obs} (the scenario has {n_obs})", obstacle)
    agent = table.get("agent", scenario.agents.leader_index + 1)
    if isinstance(agent, bool) or not isinstance(agent, int) or not 1 <= agent <= n_agents:
        raise _fail("agent", f"an agent number from 1 to {n_agents}", agent)
    duration = scenario.simulation.duration
    time = _number("time", table.get("time", duration / 2))
    if not 0 <= time <= duration:
        raise _fail("time", f"a time within the run, 0 to simulation.duration = {duration:g} s", time)
    axes = {}
    for key in AXES:
        raw = table[key]
        values = raw if isinstance(raw, list) else [raw]
        if not values:
            raise _fail(key, "a number or a non-empty list of numbers", raw)
        vals = tuple(_number(key, v) for v in values)
        if len(set(vals)) != len(vals):
            raise _fail(key, "a list without repeats", raw)
        if key == "speed_ratio" and min(vals) < 0:
            raise _fail(key, ">= 0 (|v_o| / |v_ref|)", raw)
        axes[f"encounter.{key}"] = vals
    return {"obstacle": obstacle, "agent": agent, "time": time}, axes


def encounter_overrides(scenario: Scenario, options: dict, values: dict) -> tuple[dict, float]:
    """``(overrides, relative speed)``: the scenario overrides that place the obstacle for the
    cell's ``values`` (``encounter.<axis>`` keys), as the module docstring says."""
    from reformation.sim.model import leader_reference

    t_c = options["time"]
    i, f, lead = options["agent"] - 1, 0, scenario.agents.leader_index
    if len(scenario.agents.leaders) > 1:             # several formations: the agent's own leader's reference
        from reformation.topology.formations import components

        f = next(k for k, (_, agents) in enumerate(components(scenario)) if i in agents)
        lead = scenario.agents.leader_indices[f]
    ref_pos, ref_vel = leader_reference(scenario, t_c, f)
    offsets = np.asarray(scenario.agents.offsets, float)
    q = ref_pos + offsets[i] - offsets[lead]
    speed = float(np.hypot(*ref_vel))
    if speed == 0:
        raise InputError(f"study.encounter needs the reference to move at study.encounter.time = {t_c:g} s "
                         f"(the speed ratio and the angle are relative to its velocity); got v_ref = [0, 0]")
    u = ref_vel / speed
    a = math.radians(values["encounter.approach_angle"])
    direction = np.array([math.cos(a) * u[0] - math.sin(a) * u[1], math.sin(a) * u[0] + math.cos(a) * u[1]])
    v_o = values["encounter.speed_ratio"] * speed * direction
    w = v_o - ref_vel
    rel = float(np.hypot(*w))
    if rel < 1e-9 * max(speed, 1.0):
        raise InputError(f"study.encounter: approach_angle {values['encounter.approach_angle']:g} with speed_ratio "
                         f"{values['encounter.speed_ratio']:g} moves the obstacle with the agent (relative speed 0): "
                         f"it never meets it")
    normal = np.array([-w[1], w[0]]) / rel
    at_tc = q + values["encounter.miss_distance"] * normal
    origin = at_tc - v_o * t_c
    k = options["obstacle"] - 1
    return ({f"obstacles[{k}].motion": "linear", f"obstacles[{k}].position": [float(x) for x in origin],
             f"obstacles[{k}].velocity": [float(x) for x in v_o], f"obstacles[{k}].start_time": 0.0}, rel)
