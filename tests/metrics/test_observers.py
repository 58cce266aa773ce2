"""The observer collection: the registry, a metric added from outside the package, explicit
dependencies, and the flat per-episode rows."""

import numpy as np
import pytest

from reformation.config.scenario import load_scenario
from reformation.core.geometry import norm2
from reformation.metrics import (BOOKKEEPING, DEFAULT_METRICS, Metric, MetricFrame, Metrics, MetricsAccumulator,
                                 metric_names, register_metric, unregister_metric)

from .frames import record

DEFAULT_NAMES = ("proximity", "effort", "settling", "formation_error", "link_events", "admission",
                 "communication", "infeasible", "recovery", "walls", "deadlock", "formations")


# --- a user's metric: one class, one registration -------------------------------------------

class MaxSpeed(Metric):
    """Largest agent speed of each episode."""

    name = "max_speed"

    def init(self, context):
        self.peak = np.zeros(context.batch)

    def update(self, frame):
        np.maximum(self.peak, norm2(frame.velocity).max(axis=1), out=self.peak)

    def finalize(self):
        return {"max_speed": self.peak}, {}


class StepsSettled(Metric):
    """Steps after settling, reading the settling observer (an explicit dependency)."""

    name = "steps_settled"
    requires = ("settling",)

    def init(self, context):
        self.settling = self.upstream["settling"]
        self.count = np.zeros(context.batch, np.int64)

    def update(self, frame):
        self.count += self.settling.settled_before

    def finalize(self):
        return {"steps_settled": self.count}, {}


@pytest.fixture
def user_metrics():
    """Register the two test metrics for one test only (the registry is shared)."""
    register_metric(MaxSpeed)
    register_metric(StepsSettled)
    try:
        yield
    finally:
        unregister_metric("steps_settled")
        unregister_metric("max_speed")


@pytest.fixture(scope="module")
def linear_run():
    return record(load_scenario("paper-linear", {"simulation.duration": 40.0}), batch=3, position_std=0.2)


def _collect(run, metrics=None):
    m = Metrics(run.context, metrics)
    for f in run.frames:
        m.update(f)
    return m.finalize(run.t_end)


def test_the_default_registry():
    assert metric_names() == DEFAULT_NAMES == tuple(c.name for c in DEFAULT_METRICS)


def test_a_metric_registered_from_outside_the_package(user_metrics, linear_run):
    assert metric_names() == (*DEFAULT_NAMES, "max_speed", "steps_settled")
    table = _collect(linear_run)                                   # the registered set
    speed = np.max([norm2(f.velocity).max(axis=1) for f in linear_run.frames], axis=0)
    np.testing.assert_array_equal(table.rows["max_speed"], speed)
    settle = table.rows["settle_time"]
    # settled as of the previous step: the steps after the settle step, t > settle_time
    expect = [sum(f.t > settle[b] for f in linear_run.frames) for b in range(3)]
    assert table.rows["steps_settled"].tolist() == expect and min(expect) > 0
    d = table.to_dicts()
    keys = list(d[0])
    # new flat keys come after the default ones, before the per-link group and the bookkeeping
    assert keys[keys.index("deadlocked_agents") + 1:] == ["max_speed", "steps_settled", "link_events", *BOOKKEEPING]
    assert d[0]["max_speed"] == float(speed[0])
    # the rollout's accumulator runs the registered set too
    acc = MetricsAccumulator(**linear_run.reference_kwargs())
    for f in linear_run.frames[:5]:
        acc.update(f.t, f.positions, f.obstacles, f.up, f.u_obs, f.velocity, f.error)
    assert "max_speed" in acc.finalize(1.0, linear_run.link_pairs)[0]


def test_registration_did_not_leak(linear_run):
    """Runs after the test above: the registry and the outputs are the defaults again."""
    assert metric_names() == DEFAULT_NAMES
    assert "max_speed" not in _collect(linear_run).rows


def test_an_explicit_list_needs_no_registration(linear_run):
    table = _collect(linear_run, [*DEFAULT_METRICS, MaxSpeed])
    assert "max_speed" in table.rows and "max_speed" not in metric_names()
    only = _collect(linear_run, ["settling", StepsSettled])
    assert set(only.rows) == {"settle_time", "steps_settled", *BOOKKEEPING} and not only.arrays


def test_dependencies_must_come_first_and_names_be_unique(linear_run):
    with pytest.raises(ValueError, match=r"requires \['settling'\] earlier"):
        Metrics(linear_run.context, [StepsSettled])
    with pytest.raises(ValueError, match="given twice"):
        Metrics(linear_run.context, ["settling", "settling"])
    with pytest.raises(ValueError, match="already registered"):
        register_metric(type("Other", (Metric,), {"name": "settling"}))
    with pytest.raises(ValueError, match="required by"):
        unregister_metric("settling")
    with pytest.raises(ValueError, match="requires"):
        register_metric(type("Orphan", (Metric,), {"name": "orphan", "requires": ("nowhere",)}))
    assert metric_names() == DEFAULT_NAMES


def test_outputs_are_checked():
    class Bad(Metric):
        name = "bad"

        def finalize(self):
            return {"not_flat": np.zeros((self.context.batch, 2))}, {}

    run = record(load_scenario("paper-linear", {"simulation.duration": 0.1}), batch=2)
    m = Metrics(run.context, [Bad])
    with pytest.raises(ValueError, match="row column 'not_flat' must be"):
        m.finalize()
    with pytest.raises(ValueError, match="given twice"):
        _collect(run, [*DEFAULT_METRICS, type("Dup", (MaxSpeed,), {"name": "dup"}), MaxSpeed])


# --- the flat rows ---------------------------------------------------------------------------

ROW_TYPES = {bool: "b", int: "i", float: "f"}


def test_rows_are_flat_columns_of_length_B_with_one_type_each(linear_run):
    """``rows`` is a dict of equal-length 1-D NumPy arrays: ``pandas.DataFrame(table.rows)``
    (pandas is not a dependency, so not imported here)."""
    table = _collect(linear_run, DEFAULT_METRICS)
    B, N, L = 3, linear_run.context.n_agents, linear_run.context.n_links
    assert len(table) == B
    for name, col in table.rows.items():
        assert isinstance(col, np.ndarray) and col.shape == (B,), name
        assert col.dtype.kind in "bif" and col.dtype.itemsize in (1, 8), (name, col.dtype)
    dicts = table.to_dicts()
    # the flat columns are exactly the scalar entries of the per-episode dicts, with their type
    # (NaN in a nullable column is None), and the same set for every episode
    for d in dicts:
        scalars = {k for k, v in d.items() if not isinstance(v, (list, dict))}
        assert scalars == set(table.rows)
        for k in scalars:
            if d[k] is None:
                assert k in table.nullable and table.rows[k].dtype.kind == "f"
            else:
                assert table.rows[k].dtype.kind == ROW_TYPES[type(d[k])], k
    assert table.rows["formation_restored"].dtype == bool
    assert table.rows["collisions"].dtype == np.int64 and table.rows["settle_time"].dtype == np.float64
    # per-agent arrays (B, N) are the lists, per-link arrays (B, L) the nested link_events
    for k, v in dicts[0].items():
        if isinstance(v, list):
            assert table.arrays[k].shape == (B, N)
    assert {k.split("/")[0] for k in table.arrays if "/" in k} == {"link_events"}
    assert all(table.arrays[k].shape == (B, L) for k in table.arrays if "/" in k)
    assert table.groups["link_events"] == ("breaks", "arc_breaks", "arc_recoveries", "transient_breaks",
                                            "down_at_end")


def test_nullable_columns_hold_nan_for_none():
    # paper-broken: a link is down at the end, so recovery_time and restore_time are None
    run = record(load_scenario("paper-broken", {"simulation.duration": 60.0}), batch=2)
    table = _collect(run, DEFAULT_METRICS)
    d = table.to_dicts()
    for name in ("recovery_time", "restore_time"):
        assert name in table.nullable
        for b in range(2):
            assert (d[b][name] is None) == bool(np.isnan(table.rows[name][b]))
    assert any(m["recovery_time"] is None for m in d)
    assert table.nullable == {"min_clearance", "min_clearance_per_agent", "min_agent_separation", "settle_time",
                              "recovery_time", "restore_time", "min_wall_clearance"}


def test_frames_are_frozen(linear_run):
    f = linear_run.frames[0]
    with pytest.raises(AttributeError):
        f.t = 1.0
    with pytest.raises(AttributeError):
        linear_run.context.batch = 2
    assert isinstance(f, MetricFrame)
