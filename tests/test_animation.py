"""Animations: frame timing by hand, pixels where a hand-made trajectory puts the agents,
files that read back, the command line, nothing half-written."""

from __future__ import annotations

import numpy as np
import pytest

from errors import one_line_error
from reformation.outputs.animation import Animator, animate, frame_times

GREEN, BLUE, ORANGE, RED = (44, 160, 44), (31, 119, 180), (255, 127, 14), (214, 39, 40)   # matplotlib's tab colours


def hand_trajectory():
    """Three agents on straight lines, one obstacle crossing; link 1-2 breaks from t = 1 s."""
    t = np.arange(0, 4.01, 0.05)
    T = len(t)
    pos = np.zeros((T, 1, 3, 2))
    pos[:, 0, 0] = np.stack([t, np.zeros(T)], 1)                       # leader along x
    pos[:, 0, 1] = np.stack([t, np.full(T, 2.0)], 1)
    pos[:, 0, 2] = np.stack([np.full(T, -1.0), t], 1)
    obs = np.stack([4.0 - t, np.full(T, -2.0)], 1)[:, None, None]       # (T, 1, 1, 2)
    up = np.ones((T, 1, 4), bool)
    up[t >= 1.0, 0, :2] = False
    return {"t": t, "positions": pos, "obstacles": obs, "up": up, "error": np.zeros((T, 1, 3)),
            "arcs": np.array([[1, 0], [0, 1], [2, 0], [0, 2]]), "link_pairs": np.array([[0, 1], [0, 2]]),
            "link_of_arc": np.array([0, 0, 1, 1]), "leader": np.int64(0), "offsets": np.zeros((3, 2))}


def near(img, rc, colour, radius=2, tol=90):
    """Some pixel within ``radius`` of ``rc`` has ``colour`` (antialiased lines blend with white)."""
    r, c = rc
    patch = img[max(r - radius, 0): r + radius + 1, max(c - radius, 0): c + radius + 1].reshape(-1, 3).astype(int)
    return bool((np.abs(patch - np.array(colour)).sum(axis=1) < tol).any())


def test_frame_times_by_hand():
    assert len(frame_times(150.0)) == 600                 # a 20 s video (the upper bound) at 30 fps
    assert len(frame_times(5.0)) == 300                   # a 10 s video (the lower bound)
    assert len(frame_times(15.0)) == 450                  # 15 s: real time
    assert len(frame_times(150.0, speed=10.0)) == 450     # 150 / 10 = 15 s
    assert len(frame_times(150.0, fps=12)) == 240
    ft = frame_times(15.0)
    assert ft[0] == 0.0 and ft[-1] == 15.0
    assert "fps" in one_line_error(lambda: frame_times(10.0, fps=0))
    assert "speed" in one_line_error(lambda: frame_times(10.0, speed=-1.0))


@pytest.mark.parametrize("when", [0.0, 1.5, 3.0])
def test_the_agents_are_drawn_where_the_trajectory_puts_them(when):
    traj = hand_trajectory()
    a = Animator(traj, protection_radius=0.5)
    k = a.index(when)
    assert traj["t"][k] == pytest.approx(when)
    img = a.render(k)
    p = traj["positions"][k, 0]
    assert near(img, a.pixel(*p[0]), GREEN) and near(img, a.pixel(*p[1]), BLUE) and near(img, a.pixel(*p[2]), BLUE)
    assert near(img, a.pixel(*traj["obstacles"][k, 0, 0]), ORANGE)
    assert not near(img, a.pixel(p[0][0], -3.5), GREEN)  # nothing green far from the leader
    # the link 1-2 (vertical, x = t, from y = 0.3 to 1.7 clear of the markers) is solid blue
    # before 1 s and dashed red after: sample its pixels
    along = [a.pixel(p[0][0], y) for y in np.linspace(0.3, 1.7, 15)]
    blue = sum(near(img, rc, BLUE, radius=1) for rc in along)
    red = sum(near(img, rc, RED, radius=1) for rc in along)
    assert (blue, red) == (15, 0) if when < 1.0 else (blue == 0 and red >= 5), (when, blue, red)


def test_frames_at_different_times_differ_and_are_not_blank():
    a = Animator(hand_trajectory())
    f0, f1 = a.render(0), a.render(60)
    assert len(np.unique(f0.reshape(-1, 3), axis=0)) > 20 and not np.array_equal(f0, f1)


@pytest.mark.parametrize("fmt", ["mp4", "gif"])
def test_the_file_reads_back_with_the_frames_asked_for(tmp_path, fmt):
    import imageio.v2 as imageio

    path = animate(hand_trajectory(), tmp_path / f"animation.{fmt}", fps=5, speed=0.5 if fmt == "gif" else None)
    expected = len(frame_times(4.0, fps=5, speed=0.5 if fmt == "gif" else None))   # 10 s x 5 fps; 8 s x 5 fps
    reader = imageio.get_reader(path)
    count = reader.count_frames() if fmt == "mp4" else len(reader)
    first, last = reader.get_data(0), reader.get_data(count - 1)
    assert count == expected and first.shape[:2] == (720, 960)
    assert not np.array_equal(first, last)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"animation.{fmt}"]


def test_an_interrupted_animation_leaves_nothing(tmp_path, monkeypatch):
    calls = []
    original = Animator.render

    def stop(self, k):
        calls.append(k)
        if len(calls) > 5:
            raise KeyboardInterrupt
        return original(self, k)

    monkeypatch.setattr(Animator, "render", stop)
    with pytest.raises(KeyboardInterrupt):
        animate(hand_trajectory(), tmp_path / "animation.mp4", fps=5)
    assert list(tmp_path.iterdir()) == []


def test_the_command_line(tmp_path, capsys):
    from reformation.cli.main import main

    out = tmp_path / "run"
    assert main(["run", "paper-linear", "--set", "simulation.duration=3", "--no-figures", "--animate", "gif",
                 "--fps", "4", "--out", str(out)]) == 0
    assert (out / "animation.gif").is_file()
    assert main(["animate", str(out), "--fps", "4", "--speed", "1"]) == 0
    assert (out / "animation.mp4").is_file() and "animation.mp4" in capsys.readouterr().out
    assert main(["animate", str(tmp_path)]) == 2
    assert "RUN_DIR must be a folder written by reformation run" in capsys.readouterr().err
    assert main(["run", "paper-linear", "--episodes", "2", "--animate", "--out", str(tmp_path / "x")]) == 2
    assert "--animate needs a recorded run" in capsys.readouterr().err
    assert main(["run", "paper-linear", "--set", "simulation.duration=3", "--no-figures", "--animate",
                 "--out", str(out)]) == 0                                # a rerun replaces reformation's own files


def test_a_frame_shows_the_nearest_recorded_instant():
    a = Animator(hand_trajectory())                       # recorded every 0.05 s
    assert [a.index(x) for x in (0.0, 0.024, 0.026, 0.074, 0.076, 4.0, 9.0)] == [0, 0, 1, 1, 2, 80, 80]
