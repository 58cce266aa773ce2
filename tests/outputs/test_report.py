"""report.html without a browser: self-contained, the packed trajectory reads back to the
run's, the size limit holds for a 1,100-agent run, bad input gets a one-line error, and
nothing is half-written (the page in a browser: test_report_browser.py)."""

from __future__ import annotations

import base64
import json
import re

import numpy as np
import pytest

from errors import one_line_error
from reformation.cli.main import main
from reformation.outputs.report import (MAX_FRAMES, TRAJECTORY_BYTES, build_report, folder_kind, frame_indices,
                                        pack_trajectory, write_report)
from reformation.sim.trajectory import Trajectory

PAGE_LIMIT = 20_000_000                     # bytes: the bound for a 1,100-agent run


def run_folder(path, duration=20.0):
    """``reformation run paper-linear`` for ``duration`` s into ``path`` (figures included)."""
    assert main(["run", "paper-linear", "--set", f"simulation.duration={duration}", "--out", str(path)]) == 0
    return path


def compare_folder(path):
    assert main(["compare", "paper-linear", "--laws", "paper,apf", "--seeds", "2", "--set", "simulation.duration=4",
                 "--out", str(path)]) == 0
    return path


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    base = tmp_path_factory.mktemp("report")
    return run_folder(base / "run"), compare_folder(base / "cmp")


def run_data(page: str, k: int = 0) -> dict:
    m = re.search(rf'<script type="application/json" id="run-data-{k}">(.*?)</script>', page, flags=re.S)
    assert m, f"no data block of run {k}"
    return json.loads(m[1])


def unpack(b64: str, dtype: str) -> np.ndarray:
    return np.frombuffer(base64.b64decode(b64), dtype=dtype)


def hand_trajectory(T=81, N=3):
    """Three agents on straight lines, one obstacle crossing; link 1-2 down from t = 1 s; agent 3 avoids from 2 s."""
    t = np.linspace(0.0, 4.0, T)
    pos = np.zeros((T, 1, N, 2))
    pos[:, 0, 0] = np.stack([t, np.zeros(T)], 1)
    pos[:, 0, 1] = np.stack([t, np.full(T, 2.0)], 1)
    pos[:, 0, 2] = np.stack([np.full(T, -1.0), t], 1)
    obs = np.stack([4.0 - t, np.full(T, -2.0)], 1)[:, None, None]
    up = np.ones((T, 1, 4), bool)
    up[t >= 1.0, 0, :2] = False
    u_obs = np.zeros((T, 1, N, 2))
    u_obs[t >= 2.0, 0, 2] = [0.1, 0.0]
    return Trajectory(t=t, positions=pos, obstacles=obs, up=up, u_obs=u_obs, error=np.zeros((T, 1, N)),
                      arcs=np.array([[1, 0], [0, 1], [2, 0], [0, 2]]), offsets=np.zeros((N, 2)),
                      leader=np.asarray(0), link_pairs=np.array([[0, 1], [0, 2]]), link_of_arc=np.array([0, 0, 1, 1]))


def swarm_like(T=3001, N=1100, M=15):
    """A 1,100-agent, 150 s trajectory shaped as lattice_swarm's (about 3 links per agent), no simulation."""
    rng = np.random.default_rng(0)
    t = np.arange(T) * 0.05
    side = int(np.ceil(np.sqrt(N)))
    grid = np.stack(np.divmod(np.arange(N), side), 1)[:, ::-1] * 2.0
    pos = grid[None, None] + 0.01 * t[:, None, None, None] + rng.normal(0, 0.01, (1, 1, N, 2))
    obs = rng.uniform(0, 2 * side, (1, 1, M, 2)) + 0.2 * t[:, None, None, None]
    right = [(i, i + 1) for i in range(N - 1) if (i + 1) % side]
    pairs = np.array((right + [(i, i + side) for i in range(N - side)])[: 3 * N // 2])
    L = len(pairs)
    arcs = np.concatenate([pairs, pairs[:, ::-1]])
    up = np.ones((T, 1, 2 * L), bool)
    up[1000:1200, 0, :5] = False
    return Trajectory(t=t, positions=pos, obstacles=np.broadcast_to(obs, (T, 1, M, 2)), up=up,
                      u_obs=np.zeros((T, 1, N, 2)), error=np.zeros((T, 1, N)), arcs=arcs, offsets=np.zeros((N, 2)),
                      leader=np.asarray(N // 2), link_pairs=pairs, link_of_arc=np.concatenate([np.arange(L)] * 2))


# --- the page -------------------------------------------------------------------------------

def test_the_page_is_self_contained(folders):
    run, cmp = folders
    page = build_report([run, cmp])
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    assert "Content-Security-Policy" in page and "default-src 'none'" in page       # the browser refuses any request
    for pattern in (r'\bsrc="(?!data:)', r'\bhref="(?!data:|#)', r"url\(", r"@import", r"\bfetch\(",
                    r"XMLHttpRequest", r"<script[^>]* src=", r"<link[^>]*stylesheet"):
        assert not re.search(pattern, page), pattern
    assert "https://" not in page and "http://" not in page
    pngs = sorted(p.name for p in [*run.iterdir(), *cmp.iterdir()] if p.suffix == ".png")
    assert len(re.findall(r'<img alt="[^"]+" src="data:image/png;base64,', page)) == len(pngs)
    for name in pngs:
        assert f'alt="{name}"' in page


def test_a_run_has_its_player_timeline_metrics_figures_and_scenario(folders):
    run, _ = folders
    page = build_report([run])
    for part in ('class="player"', 'class="play"', 'type="range" class="scrub"', 'class="speed"', 'canvas class="view"',
                 'canvas class="timeline"', "Link timeline", "Metrics", "Figures", "Scenario"):
        assert part in page, part
    metrics = json.loads((run / "metrics.json").read_text())
    assert f"<td>{metrics['min_clearance']:.4g}</td>" in page
    assert "[simulation]" in page and "duration = 20.0" in page                    # the resolved scenario, whole
    assert "nav class=\"tabs\"" not in page                                       # one folder: no tabs


def test_the_packed_trajectory_is_the_runs(folders):
    from reformation.core.links import links_down

    run, _ = folders
    traj = Trajectory.load(run / "trajectory.npz")
    data = run_data(build_report([run]))
    T, _, N, _ = traj.positions.shape
    assert (data["agents"], data["obstacles"], data["links"], data["leader"]) == (5, 1, 7, 4)
    assert data["frames"] == data["recorded"] == T                                # small: every instant kept
    assert data["protectionRadius"] == pytest.approx(0.8)
    np.testing.assert_array_equal(unpack(data["t"], "<f4"), traj.t.astype(np.float32))
    np.testing.assert_array_equal(unpack(data["positions"], "<f4").reshape(T, N, 2), traj.positions[:, 0].astype("f4"))
    np.testing.assert_array_equal(unpack(data["error"], "<f4").reshape(T, N), traj.error[:, 0].astype("f4"))
    link_up = ~links_down(traj.up[:, 0], traj.link_of_arc, len(traj.link_pairs))
    bits = np.unpackbits(unpack(data["linkUp"], "u1").reshape(T, -1), axis=1, bitorder="little")[:, :7]
    np.testing.assert_array_equal(bits.astype(bool), link_up)
    np.testing.assert_array_equal(unpack(data["pairs"], "<i4").reshape(-1, 2), traj.link_pairs)


def test_the_timeline_and_the_avoiding_bits_by_hand(tmp_path):
    data = pack_trajectory(hand_trajectory(), protection_radius=0.5)
    rows = {r["label"]: r["down"] for r in data["timeline"]["rows"]}
    assert rows == {"1-2": [[1.0, 4.0]]}                                          # link 1-2: down from 1 s to the end
    assert data["timeline"]["everDown"] == 1 and data["timeline"]["maxDown"] == 1
    t = unpack(data["t"], "<f4")
    avoid = np.unpackbits(unpack(data["avoiding"], "u1").reshape(len(t), -1), axis=1, bitorder="little")[:, :3]
    np.testing.assert_array_equal(avoid[:, 2], t >= 2.0)
    assert not avoid[:, :2].any()
    np.testing.assert_allclose(unpack(data["clearance"], "<f4")[0], np.hypot(4.0 - 0.0, -2.0 - 0.0), rtol=1e-6)


def test_decimation_keeps_the_ends_and_the_budget():
    assert frame_indices(3001, 10, max_frames=5).tolist() == [0, 750, 1500, 2250, 3000]
    assert frame_indices(1, 10).tolist() == [0] and frame_indices(0, 10).tolist() == []
    idx = frame_indices(3001, 13_854)                                               # a 1,100-agent instant
    assert idx[0] == 0 and idx[-1] == 3000 and len(idx) * 13_854 <= TRAJECTORY_BYTES
    assert len(frame_indices(10**6, 1)) == MAX_FRAMES
    assert np.all(np.diff(frame_indices(3001, 13_854)) >= 1)


def test_a_1100_agent_150_s_run_stays_under_20_mb():
    data = pack_trajectory(swarm_like(), protection_radius=0.8)
    assert 2 < data["frames"] < data["recorded"] == 3001                            # decimated, evenly
    t = unpack(data["t"], "<f4")
    assert t[0] == 0.0 and t[-1] == pytest.approx(150.0) and np.ptp(np.diff(t)) < 0.06
    raw = sum(len(base64.b64decode(data[k])) for k in ("t", "positions", "obstaclePositions", "error", "clearance",
                                                       "linkUp", "avoiding"))
    assert raw <= TRAJECTORY_BYTES + 16 * data["frames"]
    assert len(json.dumps(data)) < 0.75 * PAGE_LIMIT                                 # room for figures and scenario
    rows = {r["label"]: r["down"] for r in data["timeline"]["rows"]}                 # the timeline: every step, not
    assert len(rows) == 5 and all(v == [[50.0, 60.0]] for v in rows.values())       # the decimated ones


# --- comparison -------------------------------------------------------------------------------

def test_a_comparison_has_its_sortable_table_and_charts(folders):
    import csv

    _, cmp = folders
    page = build_report([cmp])
    rows = list(csv.DictReader((cmp / "comparison.csv").open()))
    table = re.search(r'<table class="comparison sortable">(.*?)</table>', page, flags=re.S)[1]
    assert table.count("<tr>") == len(rows) + 1                                       # the header and one per row
    heads = re.findall(r'<th scope="col" data-type="(\w+)"[^>]*>([^<]+)</th>', table)
    assert ("text", "scenario") in heads and ("text", "law") in heads and ("number", "min clearance") in heads
    assert "min clearance std" not in dict((h, t) for t, h in heads)                 # mean ± std in one column
    first = float(rows[0]["min_clearance_mean"])
    assert f'data-sort="{first!r}"' in table and f"{first:.3g} ± " in table
    assert page.count('src="data:image/png;base64,') == len(list(cmp.glob("comparison_*.png")))
    assert "player" not in re.sub(r"<script>.*?</script>", "", page, flags=re.S).split("<main>")[1]


# --- the command line, bad input, nothing half-written ---------------------------------------

def test_the_command_line(folders, tmp_path, capsys):
    run, cmp = folders
    assert main(["report", str(run)]) == 0
    out = capsys.readouterr().out
    assert (run / "report.html").is_file() and f"{run / 'report.html'}" in out and " MB)" in out
    (run / "report.html").unlink()                                                   # leave the run folder as it was
    target = tmp_path / "both.html"
    assert main(["report", str(run), str(cmp), "--out", str(target)]) == 0
    page = target.read_text()
    assert page.count('<section class="report-section"') == 2 and 'nav class="tabs"' in page
    assert main(["report", str(run), str(cmp), "--out", str(target)]) == 0          # a rerun replaces it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["both.html"]              # no temporary file left


def test_bad_folders_get_one_line_errors(folders, tmp_path):
    run, _ = folders
    need = "DIR must be a folder written by reformation run (with trajectory.npz) or reformation compare"
    msg = one_line_error(folder_kind, tmp_path / "nope")
    assert need in msg and "nope" in msg and "does not exist" in msg
    (tmp_path / "file.txt").write_text("x")
    assert "is not a folder" in one_line_error(folder_kind, tmp_path / "file.txt")
    (tmp_path / "empty").mkdir()
    assert "holds nothing" in one_line_error(folder_kind, tmp_path / "empty")
    assert "holds 'empty/', 'file.txt'" in one_line_error(folder_kind, tmp_path)
    mc = tmp_path / "mc"
    mc.mkdir()
    (mc / "metrics.json").write_text("{}")
    msg = one_line_error(folder_kind, mc)
    assert "no trajectory.npz" in msg and "reformation run" in msg and "scenario.toml" in msg
    assert "DIR names must differ" in one_line_error(build_report, [run, run])
    assert "at least one" in one_line_error(build_report, [])


def test_damaged_files_get_one_line_errors(folders, tmp_path):
    import shutil

    run, _ = folders
    bad = tmp_path / "bad"
    shutil.copytree(run, bad)
    (bad / "metrics.json").write_text('{"a": 1,,}')
    msg = one_line_error(build_report, [bad])
    assert "metrics.json must be JSON" in msg and str(bad / "metrics.json") in msg and "line 1" in msg
    (bad / "metrics.json").write_text("[1, 2]")
    assert "must hold a JSON object" in one_line_error(build_report, [bad])
    (bad / "metrics.json").write_text("{}")
    (bad / "trajectory.npz").write_bytes(b"not a zip")
    msg = one_line_error(build_report, [bad])
    assert "trajectory file" in msg and "trajectory.npz" in msg
    np.savez(bad / "trajectory.npz", t=np.zeros(3))
    assert "must hold the arrays" in one_line_error(build_report, [bad])
    cmp = tmp_path / "cmp"
    cmp.mkdir()
    (cmp / "comparison.csv").write_text("a,b\n1,2\n")
    msg = one_line_error(build_report, [cmp])
    assert "comparison.csv must have the columns scenario and law" in msg and "'a,b'" in msg


def test_bad_out_paths_get_one_line_errors(folders, tmp_path, capsys):
    run, _ = folders
    assert "not a folder" in one_line_error(write_report, [run], tmp_path)
    msg = one_line_error(write_report, [run], tmp_path / "no" / "such" / "report.html")
    assert "--out must be a file in an existing folder" in msg and "does not exist" in msg
    assert main(["report", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("reformation: error: DIR must be a folder written by reformation run")
    assert err.count("\n") == 1
    assert main(["report"]) == 2
    assert list(tmp_path.iterdir()) == []                                            # nothing written


def test_a_bad_folder_among_good_ones_writes_nothing(folders, tmp_path):
    run, cmp = folders
    target = tmp_path / "r.html"
    one_line_error(write_report, [run, cmp, tmp_path / "missing"], target)
    assert list(tmp_path.iterdir()) == []


def test_an_interrupted_write_leaves_nothing_and_keeps_the_old_report(folders, tmp_path, monkeypatch):
    import reformation.core.files as files

    run, _ = folders
    target = tmp_path / "report.html"
    target.write_text("old report")

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(files.os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_report([run], target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html"] and target.read_text() == "old report"
