"""The observers reproduce the previous MetricsAccumulator bit for bit on real runs.

``reference_accumulator.py`` is the accumulator of git HEAD before the redesign (verbatim);
each case records the frames of a real run (``reformation.sim.step``) once and feeds them to
the reference, to :class:`reformation.metrics.Metrics` with the default observers, and to the
compatibility :class:`reformation.metrics.MetricsAccumulator`."""

import dataclasses

import numpy as np
import pytest

from reformation.config.scenario import load_scenario, with_overrides
from reformation.metrics import DEFAULT_METRICS, Metrics, MetricsAccumulator
from reformation.studies.swarm import lattice_swarm

from .frames import assert_identical, record
from .reference_accumulator import MetricsAccumulator as Reference

# the observers the previous accumulator has (the walls and deadlock metrics came later)
PREVIOUS = tuple(c for c in DEFAULT_METRICS if c.name not in ("walls", "deadlock"))

INTRUDER = [{"motion": "static", "position": [4.0, 6.0], "forged_offset": [2.0, 2.0]}]


def _reference(run):
    ref = Reference(**run.reference_kwargs())
    for f in run.frames:
        ref.update(f.t, f.positions, f.obstacles, f.up, f.u_obs, f.velocity, f.error, lost=f.lost, silent=f.silent,
                   admitted_extra=f.admitted_extra, infeasible=f.infeasible)
    return ref.finalize(run.t_end, run.link_pairs)


def _new(run):
    m = Metrics(run.context, PREVIOUS)
    for f in run.frames:
        m.update(f)
    return m.finalize(run.t_end).to_dicts(run.link_pairs), m


def _wrapper(run):
    acc = MetricsAccumulator(**run.reference_kwargs(), metrics=PREVIOUS)
    for f in run.frames:
        acc.update(f.t, f.positions, f.obstacles, f.up, f.u_obs, f.velocity, f.error, lost=f.lost, silent=f.silent,
                   admitted_extra=f.admitted_extra, infeasible=f.infeasible)
    return acc.finalize(run.t_end, run.link_pairs)


def _check(run):
    ref = _reference(run)
    new, metrics = _new(run)
    assert_identical(new, ref)
    assert_identical(_wrapper(run), ref)
    return ref, metrics


CASES = {
    "paper-linear": lambda: load_scenario("paper-linear", {"simulation.duration": 80.0}),
    "paper-broken": lambda: load_scenario("paper-broken", {"simulation.duration": 80.0}),
    # Gilbert-Elliott loss, missed samples, noise and a sender that falls silent
    "faults": lambda: load_scenario("paper-linear", {
        "faults": {"loss_model": "gilbert_elliott", "good_to_bad": 0.1, "bad_to_good": 0.3,
                   "missed_sample_probability": 0.2},
        "sensing.noise_std": 0.02, "simulation.duration": 80.0,
        "failures": [{"agent": 3, "time": 40.0, "mode": "stop_transmitting"}]}),
    "open-trust-intruder": lambda: load_scenario("paper-linear", {"intruders": INTRUDER, "topology.trust": "open",
                                                                  "simulation.duration": 80.0}),
    "orca-infeasible": lambda: load_scenario("paper-linear", {"avoidance.law": "orca", "simulation.duration": 60.0}),
}

# what each case must exercise, so the comparison is not between zeros
EXERCISED = {
    "paper-linear": lambda m: m["links_broken"] > 0 and m["recovery_time"] is not None,
    "paper-broken": lambda m: m["links_down_at_end"] > 0 and m["recovery_time"] is None,
    "faults": lambda m: m["packets_lost"] > 0 and m["max_simultaneous_loss"] > 0,
    "open-trust-intruder": lambda m: m["intruder_links"] > 0 and m["extra_links"] > m["intruder_links"],
    "orca-infeasible": lambda m: sum(m["infeasible_steps"]) > 0,
}


@pytest.mark.parametrize("case", list(CASES))
def test_small_formations_equal_the_reference(case):
    run = record(CASES[case](), batch=3, position_std=0.2)
    ref, _ = _check(run)
    assert any(EXERCISED[case](m) for m in ref)
    assert len({m["settle_time"] for m in ref}) > 1          # the episodes differ


def test_swarm_tree_path_equals_the_reference():
    """A 60-agent lattice crossed by 15 obstacles, agents large enough to touch: the pair
    path (NearestList, SelfPairList) and the dense path both equal the reference."""
    s = lattice_swarm(60, 15, seed=2, duration=6.0, obstacle_speed=(0.3, 0.8),
                      extra={"agents": {"collision_radius": 1.3}})
    run = record(with_overrides(s, {"simulation.neighbor_search": "tree"}), batch=3, position_std=0.3)
    ref, metrics = _check(run)
    assert metrics["proximity"].tree_obstacles and metrics["proximity"].tree_agents
    assert sum(m["collisions"] for m in ref) > 0 and sum(m["agent_collisions"] for m in ref) > 0
    assert sum(sum(m["time_in_protection"]) for m in ref) > 0
    dense = dataclasses.replace(run, context=dataclasses.replace(run.context, search="dense"))
    new, metrics = _new(dense)
    assert not metrics["proximity"].tree_obstacles
    assert_identical(new, ref)
    # a large swarm has no dense adjacency: the admission metric works from the arcs alone
    _check(dataclasses.replace(run, context=dataclasses.replace(run.context, adjacency=None)))


def test_a_batch_of_one_and_no_obstacles_equal_the_reference():
    """No obstacle (clearance ``None``), one episode."""
    run = record(load_scenario("paper-linear", {"obstacles": [], "simulation.duration": 20.0}), batch=1)
    ref, _ = _check(run)
    assert ref[0]["min_clearance"] is None and ref[0]["min_clearance_per_agent"] == [None] * 5
    assert np.isnan(Metrics(run.context, DEFAULT_METRICS).finalize().rows["min_clearance"]).all()
