"""Publication figures: formats, chosen snapshot times, the per-agent x/y error plot, swarm
snapshots, and the comparison charts' reasons for a missing recovery time."""

from __future__ import annotations

import numpy as np
import pytest

from reformation.cli.main import main


def test_formats_snapshots_and_the_xy_error_plot(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "paper-linear", "--set", "simulation.duration=20", "--format", "png,pdf,svg",
                 "--snapshots", "2,10,20", "--out", str(out)]) == 0
    for name in ("snapshots", "formation_error", "formation_error_xy", "links", "clearance"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out / f"{name}.pdf").read_bytes()[:5] == b"%PDF-"
        assert b"<svg" in (out / f"{name}.svg").read_bytes()[:500]
    assert main(["run", "paper-linear", "--set", "simulation.duration=20", "--snapshots", "5,25", "--out",
                 str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert "snapshots must be times within the run, 0 to 20 s; got [25.0]" in err and err.count("\n") == 1
    assert main(["run", "paper-linear", "--format", "png,jpg", "--out", str(tmp_path / "bad2")]) == 2
    assert "--format must be a comma-separated list of png, pdf, svg; got 'png,jpg'" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists() and not (tmp_path / "bad2").exists()


def test_the_xy_errors_are_the_offset_corrected_differences(tmp_path):
    """The plotted lines against the errors computed by hand from the trajectory."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import reformation as rf
    from reformation.outputs.figures import save_figures

    s = rf.load_scenario("paper-linear", {"simulation.duration": 10.0})
    r = rf.simulate(s)
    seen = {}
    original = plt.Figure.savefig

    def grab(fig, *a, **k):
        if len(fig.axes) == 2 and fig.axes[0].get_ylabel() == "x error [m]":
            seen["lines"] = [(ln.get_label(), ln.get_ydata()) for ln in fig.axes[0].lines]
        return original(fig, *a, **k)

    plt.Figure.savefig = grab
    try:
        save_figures(r.trajectory, r.metrics, tmp_path)
    finally:
        plt.Figure.savefig = original
    p = r.trajectory["positions"][:, 0]
    off = np.asarray(s.agents.offsets, float)
    lead = s.agents.leader_index
    assert [name for name, _ in seen["lines"]] == [f"agent {a + 1}" for a in range(5) if a != lead]
    for name, y in seen["lines"]:
        a = int(name.split()[1]) - 1
        np.testing.assert_allclose(y, (p[:, a, 0] - off[a, 0]) - (p[:, lead, 0] - off[lead, 0]), rtol=0, atol=1e-12)


def test_a_swarm_snapshot_draws_density_and_the_links_near_obstacles(tmp_path):
    from reformation.outputs.figures import save_figures
    from reformation.sim import simulate
    from reformation.studies.swarm import lattice_swarm

    r = simulate(lattice_swarm(450, 5, duration=2.0))
    files = save_figures(r.trajectory, r.metrics, tmp_path, title="swarm", protection_radius=0.8)
    assert (tmp_path / "snapshots.png").stat().st_size > 20_000 and len(files) == 5


def test_comparison_charts_say_why_a_recovery_time_is_missing(tmp_path):
    from reformation.studies.compare import comparison_figures

    rows = [{"scenario": "a", "law": "paper", "runs": 1, "law_params": "", "formation_restored_share": 1.0,
             "recovery_time_mean": None, "recovery_time_std": None, "recovery_time_count": 0,
             "links_broken_mean": 0.0, "links_broken_std": 0.0},
            {"scenario": "a", "law": "none", "runs": 1, "law_params": "", "formation_restored_share": 0.0,
             "recovery_time_mean": None, "recovery_time_std": None, "recovery_time_count": 0,
             "links_broken_mean": 2.0, "links_broken_std": 0.0}]
    for key in ("collisions", "min_clearance", "final_formation_error", "path_length", "intervention_effort",
                "deadlocked_agents", "wall_collisions"):
        for r in rows:
            r[f"{key}_mean"], r[f"{key}_std"] = 1.0, 0.0
    import matplotlib.pyplot as plt

    texts = []
    original = plt.Figure.savefig

    def grab(fig, *a, **k):
        if fig.axes[0].get_title().startswith("recovery time"):
            texts.extend(t.get_text() for t in fig.axes[0].texts)
            assert fig.legends and not fig.axes[0].get_legend()            # the legend beside the bars
        return original(fig, *a, **k)

    plt.Figure.savefig = grab
    try:
        comparison_figures(rows, tmp_path)
    finally:
        plt.Figure.savefig = original
    assert texts == ["never broke", "never recovered"]


def test_swarm_writes_the_figures_of_episode_0(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["swarm", "--agents", "450", "--obstacles", "3", "--duration", "1", "--out", str(out)]) == 0
    assert {"snapshots.png", "formation_error_xy.png", "metrics.json"} <= {p.name for p in out.iterdir()}
    many = tmp_path / "many"
    assert main(["swarm", "--agents", "450", "--obstacles", "3", "--duration", "1", "--episodes", "5",
                 "--out", str(many)]) == 0
    assert "no figures for more than 4 episodes" in capsys.readouterr().out
    assert not list(many.glob("*.png"))
