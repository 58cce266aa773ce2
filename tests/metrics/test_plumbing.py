"""The collection's plumbing, where the default run never looks: a context built from lists,
the defaults of MetricContext and MetricsAccumulator, an empty table, a collection finalized
before any frame, per-link float arrays with NaN (nullable or not), and the accumulator's
``settled``. Each case was a surviving mutant of tools/mutate.py (docs/testing.md)."""

from __future__ import annotations

import math

import numpy as np

from reformation.metrics import MetricContext, MetricFrame, Metrics, MetricsAccumulator
from reformation.metrics.base import EpisodeTable, Metric


def _context(**kw):
    base = dict(batch=1, n_agents=2, arcs=[[0, 1], [1, 0]], link_of_arc=[0, 0], n_links=1, dt=0.5,
                obstacle_radius=0.2, agent_radius=0.1, protection_radius=0.8, settle_tolerance=0.05,
                restore_tolerance=0.01)
    return MetricContext(**{**base, **kw})


def test_a_context_from_lists_and_scalars_is_normalised():
    c = _context()
    assert c.obstacle_radius.shape == (1,) and c.obstacle_radius.dtype == float and c.n_obstacles == 1
    assert c.arcs.shape == (2, 2) and c.n_arcs == 2
    np.testing.assert_array_equal(c.link_of_arc, [0, 0])
    assert c.link_of_arc.shape == (2,)
    flat = _context(arcs=[0, 1, 1, 0], link_of_arc=[[0], [0]], obstacle_radius=[[0.2, 0.3]])
    assert flat.arcs.tolist() == [[0, 1], [1, 0]] and flat.link_of_arc.tolist() == [0, 0]
    assert flat.obstacle_radius.tolist() == [0.2, 0.3]


def test_context_defaults():
    c = _context()
    assert (c.search, c.n_intruders, c.adjacency, c.link_pairs) == ("auto", 0, None, None)
    acc = MetricsAccumulator(batch=1, n_agents=2, arcs=np.array([[0, 1], [1, 0]]), adjacency=None,
                             link_of_arc=np.array([0, 0]), n_links=1, dt=0.5, obstacle_radius=[],
                             agent_radius=0.1, protection_radius=0.8, settle_tolerance=0.05, restore_tolerance=0.01)
    assert acc.context.n_intruders == 0 and acc.context.search == "auto"


def test_the_accumulator_says_which_episodes_settled():
    # two episodes: the first in formation (error 0), the second 1 m off; settled after one frame
    acc = MetricsAccumulator(batch=2, n_agents=2, arcs=np.array([[0, 1]]), adjacency=None,
                             link_of_arc=np.array([0]), n_links=1, dt=0.5, obstacle_radius=[],
                             agent_radius=0.1, protection_radius=0.8, settle_tolerance=0.05, restore_tolerance=0.01)
    assert acc.settled.tolist() == [False, False]
    z = np.zeros((2, 2, 2))
    acc.update(0.0, z, np.zeros((2, 0, 2)), np.ones((2, 1), bool), z, z, np.array([[0.0, 0.0], [0.0, 1.0]]))
    assert acc.settled.tolist() == [True, False]


def test_an_empty_table_has_no_rows():
    assert len(EpisodeTable(rows={}, arrays={}, order=(), nullable=frozenset())) == 0
    assert len(EpisodeTable(rows={"x": np.zeros(3)}, arrays={}, order=("x",), nullable=frozenset())) == 3


def test_finalized_before_any_frame():
    table = Metrics(_context(), metrics=[]).finalize()
    assert table.rows["duration"].tolist() == [0.0]
    assert table.rows["steps"].tolist() == [-1]
    one = Metrics(_context(), metrics=[])
    z = np.zeros((1, 2, 2))
    one.update(MetricFrame(2.5, z, np.zeros((1, 0, 2)), np.ones((1, 2), bool), z, z, np.zeros((1, 2))))
    t = one.finalize()
    assert (t.rows["duration"].tolist(), t.rows["steps"].tolist()) == ([2.5], [0])


def test_per_link_float_arrays_keep_nan_unless_nullable():
    pairs = np.array([[0, 1], [1, 2]])
    arrays = {"g/x": np.array([[1.5, math.nan]]), "g/y": np.array([[math.nan, 2.0]])}
    table = EpisodeTable(rows={"r": np.array([0])}, arrays=arrays, order=("r",), nullable=frozenset({"g/y"}),
                         link_pairs=pairs)
    (d,) = table.to_dicts()
    assert d["g"]["1-2"]["x"] == 1.5 and math.isnan(d["g"]["2-3"]["x"])
    assert d["g"]["1-2"]["y"] is None and d["g"]["2-3"]["y"] == 2.0


def test_a_metric_of_arrays_only_is_in_the_order():
    class PerAgent(Metric):
        name = "per_agent_probe"

        def finalize(self):
            return {}, {"probe": np.ones((self.context.batch, self.context.n_agents))}

    t = Metrics(_context(), metrics=[PerAgent]).finalize()
    assert t.order == ("probe",) and t.to_dicts()[0]["probe"] == [1.0, 1.0]


def test_a_group_is_split_at_the_first_slash_only():
    table = EpisodeTable(rows={}, arrays={"g/a/b": np.zeros((1, 1)), "g/c": np.zeros((1, 1)), "agent": np.zeros((1, 2))},
                         order=(), nullable=frozenset())
    assert table.groups == {"g": ("a/b", "c")}


def test_loss_rate_of_a_single_message():
    # One arc-frame in range with a transmitting sender, its message lost: 1 of 1 -> rate 1.0
    # (the "no message sent" guard is sent > 0, not sent > 1); a second episode sends nothing.
    from reformation.metrics.communication import CommunicationLoss

    ctx = _context(batch=2, arcs=[[0, 1]], link_of_arc=[0])
    m = Metrics(ctx, metrics=[CommunicationLoss])
    z = np.zeros((2, 2, 2))
    m.update(MetricFrame(0.0, z, np.zeros((2, 0, 2)), np.array([[True], [False]]), z, z, np.zeros((2, 2)),
                         lost=np.array([[True], [False]]), silent=np.array([[False], [False]])))
    rows = m.finalize().rows
    assert rows["packets_lost"].tolist() == [1, 0] and rows["packet_loss_rate"].tolist() == [1.0, 0.0]


def test_tree_path_separation_of_agents_placed_symmetrically_about_the_origin():
    # The KD-tree path seeds the smallest separation from each agent's nearest neighbour,
    # |p_j - p_i|; agents at (+-1, 0) and (0, +-3) are 2 m apart at the closest while
    # |p_i + p_j| is 0 for the symmetric pairs (a sign slip there would report 0).
    from reformation.metrics.proximity import Proximity

    pos = np.array([[[1.0, 0.0], [-1.0, 0.0], [0.0, 3.0], [0.0, -3.0]]])
    ctx = _context(n_agents=4, search="tree", obstacle_radius=[], arcs=np.zeros((0, 2), int),
                   link_of_arc=np.zeros(0, int), n_links=0)
    m = Metrics(ctx, metrics=[Proximity])
    z = np.zeros((1, 4, 2))
    m.update(MetricFrame(0.0, pos, np.zeros((1, 0, 2)), np.zeros((1, 0), bool), z, z, np.zeros((1, 4))))
    assert m.finalize().rows["min_agent_separation"].tolist() == [2.0]
