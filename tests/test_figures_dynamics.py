"""The snapshot figure draws each agent's heading where the trajectory has headings (the
unicycle), as one ``quiver`` per panel, and draws nothing more for a model without them."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.quiver import Quiver  # noqa: E402

import reformation as rf  # noqa: E402
from reformation.config.scenario import with_overrides  # noqa: E402
from reformation.outputs import figures, save_figures  # noqa: E402
from reformation.studies.swarm import lattice_swarm  # noqa: E402

SHORT = {"simulation.duration": 5.0}


@pytest.fixture
def captured(monkeypatch):
    """The figures :func:`save_figures` writes, by file name, captured before they are closed:
    ``{name: [the artists of each of its axes]}``."""
    seen: dict[str, list[list]] = {}
    original = figures._save

    def capture(fig, path, plt, formats=("png",)):
        seen[path.name] = [list(ax.get_children()) for ax in fig.axes]
        return original(fig, path, plt, formats)

    monkeypatch.setattr(figures, "_save", capture)
    return seen


def quivers(axes_artists) -> list[list[Quiver]]:
    """The Quivers of each axes."""
    return [[a for a in artists if isinstance(a, Quiver)] for artists in axes_artists]


def kinds(axes_artists) -> list[list[str]]:
    """The artist types of each axes, Quivers left out, sorted."""
    return [sorted(type(a).__name__ for a in artists if not isinstance(a, Quiver)) for artists in axes_artists]


def _figures(result, out):
    return save_figures(result.trajectory, result.metrics, out, title=result.scenario.name,
                        protection_radius=result.model.law.protection_radius, collision_radius=0.2)


def test_unicycle_snapshots_draw_one_quiver_of_headings_per_panel(tmp_path, captured):
    result = rf.simulate(rf.load_scenario("paper-linear", {"agents.dynamics": "unicycle", **SHORT}))
    traj = result.trajectory
    snapshot_steps = [figures._index(traj.t, when) for when in figures.encounter_times(traj, result.metrics)]
    written = _figures(result, tmp_path)
    assert [p.name for p in written] == ["snapshots.png", "formation_error.png", "formation_error_xy.png", "links.png",
                                         "clearance.png"]
    assert all(p.stat().st_size > 0 for p in written)
    assert [len(q) for q in quivers(captured["snapshots.png"])] == [1, 1, 1]      # one quiver per panel
    n = result.scenario.agents.count
    for (quiver,), k in zip(quivers(captured["snapshots.png"]), snapshot_steps):
        assert quiver.N == n
        # the arrows sit at the controlled points and point along the recorded headings
        np.testing.assert_allclose(quiver.get_offsets(), traj.positions[k, 0], atol=1e-12)
        np.testing.assert_allclose(np.arctan2(quiver.V, quiver.U), traj.headings[k, 0], atol=1e-12)
        assert quiver.pivot == "tip"                                         # tip at the controlled point
    # the other figures draw no headings
    assert all(not q for name in ("formation_error.png", "formation_error_xy.png", "links.png", "clearance.png")
               for q in quivers(captured[name]))


@pytest.mark.parametrize("dynamics", ["single_integrator", "double_integrator"])
def test_models_without_headings_draw_no_arrows(tmp_path, captured, dynamics):
    result = rf.simulate(rf.load_scenario("paper-linear", {"agents.dynamics": dynamics, **SHORT}))
    assert result.trajectory.headings is None
    _figures(result, tmp_path)
    assert all(not q for artists in captured.values() for q in quivers(artists))


def test_dropping_headings_draws_as_without(tmp_path, captured):
    # the same unicycle trajectory without its headings: the snapshot has no arrows, and the
    # rest of the panels is the same (same artist types, same counts)
    result = rf.simulate(rf.load_scenario("paper-linear", {"agents.dynamics": "unicycle", **SHORT}))
    traj = dict(result.trajectory)
    save_figures(traj, result.metrics, tmp_path)
    with_arrows = dict(captured)
    del traj["headings"]
    save_figures(traj, result.metrics, tmp_path)
    assert [len(q) for q in quivers(with_arrows["snapshots.png"])] == [1, 1, 1]
    assert [len(q) for q in quivers(captured["snapshots.png"])] == [0, 0, 0]
    for name in captured:
        assert kinds(with_arrows[name]) == kinds(captured[name]), name


def test_swarm_headings_are_one_quiver_per_panel(tmp_path, captured):
    n = figures.LABEL_MAX + 8
    s = with_overrides(lattice_swarm(n, 2, duration=1.0), {"agents.dynamics": "unicycle"})
    result = rf.simulate(s)
    assert result.trajectory.headings.shape[2] == n
    save_figures(result.trajectory, result.metrics, tmp_path)
    drawn = quivers(captured["snapshots.png"])
    assert [len(q) for q in drawn] == [1, 1, 1]
    assert all(q[0].N == n for q in drawn)
