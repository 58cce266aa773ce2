"""What a run and a graph are judged by, as the reports write it, against references written here.

* the topology report's Theorem 2 verdicts and certificate (dense and sparse), against arc
  deletions enumerated by hand and a breadth-first search in plain Python;
* ``metrics.json``'s ``predicted_resilience``, ``outage_exceeded_resilience`` and step bounds,
  against the same enumeration, ``1 / max in-degree``, and the spectral radius of the Euler
  step matrix on either side of the bound; ``max_simultaneous_outage`` from ``trajectory.npz``;
* ``reformation run`` with several scenarios: one folder each, the same files as one run each;
* ``reformation audit --counterexamples K``: K lines per law, the numbers of the audit, each
  ``d_m`` recomputed from its ``P``, ``V`` and push;
* the figures: what the snapshot panels draw (agents, obstacles, links up and down, trails, the
  times in the titles) and the clearance curve, against ``trajectory.npz`` at those times.

Adjacency convention (docs/topology.md): ``A[i, j] = 1`` when agent ``i`` hears agent ``j``;
the reports number agents from 1 and write an arc as ``[receiver, sender]``.
"""

from __future__ import annotations

import itertools
import json
import math
import re
from collections import deque

import numpy as np
import pytest

from reformation.cli.main import main
from reformation.config.scenario import load_scenario
from reformation.topology.report import report_text, sparse_report, topology_report

# --- references -------------------------------------------------------------------------


def arcs_of(A) -> list[tuple[int, int]]:
    """Arcs (receiver, sender), 0-based."""
    return [(i, j) for i in range(len(A)) for j in range(len(A)) if A[i][j]]


def reached(n: int, arcs, root: int) -> set[int]:
    """Agents the root reaches over ``arcs`` (receiver, sender): breadth-first, in plain Python."""
    hears = {j: [] for j in range(n)}
    for i, j in arcs:
        hears[j].append(i)
    seen, todo = {root}, deque([root])
    while todo:
        for i in hears[todo.popleft()]:
            if i not in seen:
                seen.add(i)
                todo.append(i)
    return seen


def resilience_by_enumeration(A, root: int) -> int:
    """The most arcs that any deletion may remove with the root still reaching everyone (-1:
    it does not reach everyone with none removed)."""
    n, arcs = len(A), arcs_of(A)
    k = -1
    while k + 1 <= len(arcs):
        if all(len(reached(n, [a for a in arcs if a not in gone], root)) == n
               for gone in map(set, itertools.combinations(arcs, k + 1))):
            k += 1
        else:
            return k
    return k


def check_cut(A, root: int, cut_1based, size: int):
    """``cut`` (report form) has ``size`` arcs of A, cuts agents off, and is exactly the set of
    arcs leaving the root's side after it is removed (a real cut, not just some arcs)."""
    cut = {(i - 1, j - 1) for i, j in cut_1based}
    arcs = arcs_of(A)
    assert len(cut) == size and cut <= set(arcs)
    side = reached(len(A), [a for a in arcs if a not in cut], root)
    assert len(side) < len(A)
    assert cut == {(i, j) for i, j in arcs if j in side and i not in side}
    return sorted(set(range(len(A))) - side)


def check_arborescences(A, root: int, trees_1based, count: int):
    """``count`` pairwise arc-disjoint spanning arborescences of A rooted at ``root``."""
    n, arcs = len(A), set(arcs_of(A))
    used = set()
    assert len(trees_1based) == count
    for tree in trees_1based:
        t = {(i - 1, j - 1) for i, j in tree}
        assert len(t) == len(tree) == n - 1 and t <= arcs
        assert sorted(i for i, _ in t) == [a for a in range(n) if a != root]      # one in-arc each, none to root
        assert reached(n, t, root) == set(range(n))
        assert not (t & used)
        used |= t


def grounded_laplacian(A, root: int) -> np.ndarray:
    A = np.asarray(A, float)
    L = np.diag(A.sum(axis=1)) - A
    keep = [a for a in range(len(A)) if a != root]
    return L[np.ix_(keep, keep)]


def spectral_radius_of_step(A, root: int, h: float) -> float:
    """rho(I - h L_g): the Euler step of the followers' errors, eq. (2), with h = gain * dt."""
    Lg = grounded_laplacian(A, root)
    return float(np.max(np.abs(np.linalg.eigvals(np.eye(len(Lg)) - h * Lg))))


PAPER_LINEAR = load_scenario("paper-linear").adjacency_matrix()
PAPER_BROKEN = load_scenario("paper-broken").adjacency_matrix()
CYCLE = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]])           # 1 -> 2 -> 3 -> 1


def _random_graph(seed: int, n: int = 6, p: float = 0.55):
    rng = np.random.default_rng(seed)
    A = (rng.random((n, n)) < p).astype(int)
    np.fill_diagonal(A, 0)
    A[0] = 0                                                    # agent 1 a true leader (no in-arcs)
    return A


# the root (agent 1) reaches agent 2 only; agents 3 and 4 hear each other
UNREACHED = np.array([[0, 0, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]])

GRAPHS = {"paper-linear": (PAPER_LINEAR, 4), "paper-broken": (PAPER_BROKEN, 4), "cycle": (CYCLE, 0),
          "unreached": (UNREACHED, 0), **{f"random{s}": (_random_graph(s), 0) for s in range(6)}}


# --- the topology report: Theorem 2 and the certificate ----------------------------------


@pytest.mark.parametrize("name", GRAPHS)
def test_theorem2_section_and_certificate_of_the_dense_report(name):
    A, root = GRAPHS[name]
    k = resilience_by_enumeration(A, root)
    r = topology_report(A, root + 1)
    assert r["fixed_root_resilience"] == k
    if k < 0:
        assert r["theorem2"] == [] and not r["reaches_all"]
        return
    # exactly the two verdicts around the resilience: n = k holds, n = k + 1 fails
    assert [(v["n"], v["holds"], v["cut_condition"]) for v in r["theorem2"]] == [(k, True, True), (k + 1, False, False)]
    assert r["theorem2"][0]["violating_cut"] is None
    # n = k + 1 fails on a real cut of k + 1 = n arcs: Theorem 2's "at least n + 1 arcs leave
    # every S containing the root" is false there
    assert check_cut(A, root, r["theorem2"][1]["violating_cut"], k + 1)
    check_cut(A, root, r["min_cut"], k + 1)
    # the certificate: k + 1 arc-disjoint spanning arborescences (Edmonds), so no k deletions cut anyone off
    check_arborescences(A, root, r["certificate"], k + 1)
    text = report_text(r, name)
    assert f"  Theorem 2, n = {k}     : holds" in text.splitlines()
    assert f"  link resilience       : {r['link_resilience']}  (counting a broken two-way link once)" in text.splitlines()
    cut_text = ", ".join(f"{j}->{i}" for i, j in r["theorem2"][1]["violating_cut"])
    assert f"  Theorem 2, n = {k + 1}     : fails (cut {cut_text})" in text.splitlines()
    for t, tree in enumerate(r["certificate"], 1):
        assert f"    T{t}: {', '.join(f'{j}->{i}' for i, j in tree)}" in text.splitlines()


def test_theorem2_of_the_paper_graph_by_hand():
    # paper-linear, root 5 (docs/paper.md): the leader sends to agents 1 and 3 only, so deleting
    # those two arcs cuts everyone off, and no single arc does (agents 1 and 3 hear each other
    # and relay to 2 and 4 over two disjoint routes). The sections as the report writes them:
    r = topology_report(PAPER_LINEAR, 5)
    assert r["theorem2"] == [{"n": 1, "holds": True, "cut_condition": True, "violating_cut": None},
                             {"n": 2, "holds": False, "cut_condition": False, "violating_cut": [[1, 5], [3, 5]]}]
    assert len(r["certificate"]) == 2


@pytest.mark.parametrize("name", GRAPHS)
def test_the_sparse_report_gives_the_same_theorem2_section(name):
    A, root = GRAPHS[name]
    k = resilience_by_enumeration(A, root)
    r = sparse_report(len(A), [(i, j) for i, j in arcs_of(A)], root + 1)
    assert r["certificate_kind"] == "merged-source walks" and r["certificate_checked"] is True
    assert r["certificate"] == []
    if k < 0:
        assert r["theorem2"] == []
        return
    assert [(v["n"], v["holds"], v["cut_condition"]) for v in r["theorem2"]] == [(k, True, True), (k + 1, False, False)]
    assert r["theorem2"][0]["violating_cut"] is None
    check_cut(A, root, r["theorem2"][1]["violating_cut"], k + 1)
    text = report_text(r, name)
    assert f"  certificate           : {k + 1} arc-disjoint walk{'' if k == 0 else 's'} to every agent" in text


@pytest.mark.parametrize("name", GRAPHS)
def test_the_sparse_report_agrees_with_the_dense_one(name):
    # The arc-list report (above DENSE_REPORT_MAX_AGENTS agents) against the dense one (itself
    # checked against enumeration above and in tests/topology/test_resilience.py), field by field;
    # the cuts may be other minimum cuts, so they are checked as cuts.
    A, root = GRAPHS[name]
    dense = topology_report(A, root + 1)
    sparse = sparse_report(len(A), [(i, j) for i, j in arcs_of(A)], root + 1)
    for key in ("n_agents", "root", "undirected", "reaches_all", "fixed_root_resilience", "link_resilience",
                "any_root_resilience", "step_bound_gershgorin"):
        assert sparse[key] == dense[key], key
    k = dense["fixed_root_resilience"]
    if dense["reaches_all"]:
        assert sorted(check_cut(A, root, sparse["min_cut"], k + 1)) == [a - 1 for a in sparse["cut_off"]]
        # the link cut's cut-off: the agents the root misses once both arcs of each cut link are gone
        gone = {(i - 1, j - 1) for a, b in sparse["min_link_cut"] for i, j in ((a, b), (b, a))}
        missed = set(range(len(A))) - reached(len(A), [e for e in arcs_of(A) if e not in gone], root)
        assert sparse["link_cut_off"] == sorted(a + 1 for a in missed) and missed
    else:
        assert sparse["min_cut"] == [] and sparse["cut_off"] == dense["cut_off"] == sparse["link_cut_off"]
    in_neighbours = any(A[root])
    assert any("has in-neighbours" in w for w in sparse["warnings"]) is in_neighbours
    assert any("does not reach agents" in w for w in sparse["warnings"]) is (not dense["reaches_all"])
    assert any("no positive gain*dt" in w for w in sparse["warnings"]) is (not dense["reaches_all"])
    assert any("no positive gain*dt" in w for w in dense["warnings"]) is (not dense["reaches_all"])
    if not dense["reaches_all"]:
        assert sparse["step_bound_spectral"] == 0.0 == dense["step_bound_spectral"]
    # the flag says whether the arc-list report has the exact bound: then it is the dense one's
    # (to the rounding of another eigen-solver), else it is None and only Gershgorin's is given
    if sparse["step_bound_spectral_computed"]:
        assert sparse["step_bound_spectral"] == pytest.approx(dense["step_bound_spectral"], rel=1e-9)
    else:
        assert sparse["step_bound_spectral"] is None and not dense["undirected"]


def test_analyze_topology_roots_at_agent_1_by_default():
    from reformation.topology.report import analyze_topology

    assert analyze_topology(PAPER_LINEAR) == topology_report(PAPER_LINEAR, 1)
    assert analyze_topology(PAPER_LINEAR, root=5) == topology_report(PAPER_LINEAR, 5)


def test_unreached_agents_by_hand():
    r = topology_report(UNREACHED, 1)
    assert (r["reaches_all"], r["fixed_root_resilience"], r["cut_off"], r["min_cut"]) == (False, -1, [3, 4], [])
    assert "root 1 does not reach agents [3, 4]" in r["warnings"]
    s = sparse_report(4, arcs_of(UNREACHED), 1)
    assert (s["reaches_all"], s["fixed_root_resilience"], s["cut_off"]) == (False, -1, [3, 4])
    assert "root 1 does not reach agents [3, 4]" in s["warnings"]


def test_the_report_switches_to_the_arc_list_above_sixty_agents():
    from reformation.topology.formats import Graph
    from reformation.topology.report import DENSE_REPORT_MAX_AGENTS, graph_report

    assert DENSE_REPORT_MAX_AGENTS == 60
    for n, kind in ((60, None), (61, "merged-source walks")):
        ring = [(i, (i + 1) % n) for i in range(n)] + [((i + 1) % n, i) for i in range(n)]
        r = graph_report(Graph(n, sorted(ring)), 1)
        assert r.get("certificate_kind") == kind
        assert r["fixed_root_resilience"] == 1 and (len(r["certificate"]) == 2) is (kind is None)


def test_single_agent_report_says_so():
    r = topology_report(np.zeros((1, 1), int), 1)
    assert r["warnings"] == ["single agent: no arcs to delete; resilience reported as 0 by convention"]
    assert r["theorem2"] == [{"n": 0, "holds": True, "cut_condition": True, "violating_cut": None},
                             {"n": 1, "holds": True, "cut_condition": True, "violating_cut": None}]
    assert not any("single agent" in w for w in topology_report(np.array([[0, 0], [1, 0]]), 1)["warnings"])


def test_topology_cli_json_carries_both_sections(capsys):
    assert main(["topology", "paper-linear", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["theorem2"] == topology_report(PAPER_LINEAR, 5)["theorem2"]
    check_arborescences(PAPER_LINEAR, 4, r["certificate"], 2)


# --- metrics.json: Theorem 2's prediction and the step bounds ----------------------------


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """One command, two scenarios: paper-linear as shipped (links break: 2 arcs down at once
    after settling, resilience 1) and paper-broken with a range no motion leaves (no arc ever
    down: outage 0 = its resilience 0, the boundary case of "exceeded")."""
    import contextlib
    import io

    base = tmp_path_factory.mktemp("runs")
    out = base / "both"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["run", "paper-linear", "paper-broken", "--out", str(out), "--no-figures"]) == 0
    return base, out, printed.getvalue()


def _npz(folder):
    with np.load(folder / "trajectory.npz") as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize(("name", "A"), [("paper-linear", PAPER_LINEAR), ("paper-broken", PAPER_BROKEN)])
def test_metrics_json_theorem2_and_step_bounds(two_runs, name, A):
    _, out, _ = two_runs
    m = json.loads((out / name / "metrics.json").read_text())
    root = 4
    predicted = resilience_by_enumeration(A, root)
    assert m["predicted_resilience"] == predicted
    # max_simultaneous_outage, from the recorded arc states: most arcs down at one frame after settling
    tr = _npz(out / name)
    k_s = int(np.flatnonzero(np.isclose(tr["t"], m["settle_time"], rtol=0, atol=1e-9))[0])
    down = (~tr["up"][:, 0]).sum(axis=1)
    assert m["max_simultaneous_outage"] == int(down[k_s + 1:].max(initial=0))
    assert m["outage_exceeded_resilience"] is (m["max_simultaneous_outage"] > predicted)
    # Gershgorin: 1 / the largest in-degree, exactly
    assert m["step_bound_gershgorin"] == 1.0 / max(int(row.sum()) for row in A)
    # spectral: the Euler step of eq. (2) is stable just below the bound and not just above it
    h = m["step_bound_spectral"]
    assert spectral_radius_of_step(A, root, h * (1 - 1e-9)) < 1 < spectral_radius_of_step(A, root, h * (1 + 1e-9))
    assert m["gain_dt"] == 0.05 < h


def test_recorded_outcomes_of_the_two_runs(two_runs):
    # paper-linear: the obstacle breaks 2 arcs at once, more than the resilience 1 (recorded,
    # docs/paper.md; the count is cross-checked from trajectory.npz above). paper-broken: its
    # shipped run breaks links too (its resilience is 0).
    _, out, _ = two_runs
    linear = json.loads((out / "paper-linear" / "metrics.json").read_text())
    assert (linear["predicted_resilience"], linear["max_simultaneous_outage"], linear["outage_exceeded_resilience"]) \
        == (1, 2, True)


def test_outage_equal_to_the_resilience_is_not_exceeded(tmp_path):
    # paper-broken (resilience 0) with a range no motion leaves: no arc down, 0 = 0, not exceeded.
    out = tmp_path / "r"
    assert main(["run", "paper-broken", "--out", str(out), "--no-figures", "--set", "topology.comm_range=1000"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert (m["predicted_resilience"], m["max_simultaneous_outage"], m["outage_exceeded_resilience"]) == (0, 0, False)
    assert not (~_npz(out)["up"]).any()


def test_a_multi_scenario_run_writes_what_single_runs_write(two_runs):
    base, out, printed = two_runs
    assert sorted(p.name for p in out.iterdir()) == ["paper-broken", "paper-linear"]
    for name in ("paper-linear", "paper-broken"):
        single = base / f"single-{name}"
        assert main(["run", name, "--out", str(single), "--no-figures"]) == 0
        assert sorted(p.name for p in (out / name).iterdir()) == sorted(p.name for p in single.iterdir())
        assert json.loads((out / name / "metrics.json").read_text()) == json.loads((single / "metrics.json").read_text())
        a, b = _npz(out / name), _npz(single)
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
        assert (out / name / "scenario.toml").read_text() == (single / "scenario.toml").read_text()
    assert printed.index("== paper-linear ==") < printed.index(f"  -> {out}/paper-linear/") \
        < printed.index("== paper-broken ==") < printed.index(f"  -> {out}/paper-broken/")
    assert printed.count(f"  -> {out}/paper-linear/") == 1 and printed.count(f"  -> {out}/paper-broken/") == 1


# --- reformation audit --counterexamples K --------------------------------------------------


_CX = re.compile(r"^  counterexample \((?P<law>[^)]*)\): P = \((?P<P>[^)]*)\), V = \((?P<V>[^)]*)\), "
                 r"push = \((?P<u>[^)]*)\): d_m (?P<before>[0-9.]+) -> (?P<after>[0-9.]+)$")


def _d_m(P, V):
    return abs(P[0] * V[1] - P[1] * V[0]) / math.hypot(V[0], V[1])


@pytest.mark.parametrize("k", [0, 3, 9])
def test_audit_prints_k_counterexamples_per_law_with_the_audit_s_numbers(k, capsys):
    from reformation.studies.audit import approach_audit

    assert main(["audit", "--samples", "2000", "--laws", "paper,corrected", "--counterexamples", str(k)]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "counterexample" in ln]
    found = [_CX.match(ln) for ln in lines]
    assert all(found)
    paper = approach_audit("paper", samples=2000, seed=0)
    expected = paper.counterexamples[:k]                         # the audit keeps 5; corrected has none
    assert len(paper.counterexamples) == 5
    assert [f["law"] for f in found] == ["paper"] * len(expected)
    for f, (P, V, u, before, after) in zip(found, expected):
        assert [float(x) for x in f["P"].split(", ")] == [round(x, 3) for x in P]
        assert [float(x) for x in f["V"].split(", ")] == [round(x, 3) for x in V]
        assert [float(x) for x in f["u"].split(", ")] == [round(x, 3) for x in u]
        assert f["before"] == f"{before:.4f}" and f["after"] == f"{after:.4f}"
        # the printed d_m are the configuration's, one Euler step of 1e-3 apart, and d_m fell
        assert before == pytest.approx(_d_m(P, V), rel=1e-12)
        assert after == pytest.approx(_d_m((P[0] - 1e-3 * u[0], P[1] - 1e-3 * u[1]), V), rel=1e-12)
        assert after < before


# --- figures: what is drawn is the trajectory at the snapshot times -----------------------


def _capture_figures(monkeypatch_target):
    """Wrap reformation.outputs.figures._save so that each figure is kept by its file stem."""
    import matplotlib

    matplotlib.use("Agg")
    from reformation.outputs import figures as F

    kept = {}
    original = F._save

    def keep(fig, path, plt, formats=("png",)):
        kept[path.stem] = fig
        return original(fig, path, plt, formats)

    monkeypatch_target.setattr(F, "_save", keep)
    return kept


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """paper-linear for 75 s (2 arcs down from 60.7 s to the end), snapshots at 2, 65 and 75 s;
    every figure kept as it is saved."""
    out = tmp_path_factory.mktemp("fig")
    with pytest.MonkeyPatch.context() as mp:
        figures = _capture_figures(mp)
        assert main(["run", "paper-linear", "--set", "simulation.duration=75", "--snapshots", "2,65,75",
                     "--out", str(out)]) == 0
    return figures, _npz(out), json.loads((out / "metrics.json").read_text())


def _collections(ax):
    from matplotlib.collections import LineCollection, PathCollection

    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    points = [c for c in ax.collections if isinstance(c, PathCollection)]
    return lines, points


def test_snapshot_panels_draw_the_trajectory_at_their_times(drawn):
    figures, tr, _ = drawn
    fig = figures["snapshots"]
    pos, obs, up = tr["positions"][:, 0], tr["obstacles"][:, 0], tr["up"][:, 0]
    pairs, link_of_arc = tr["link_pairs"], tr["link_of_arc"]
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in panels] == ["t = 2 s", "t = 65 s", "t = 75 s"]
    any_down = False
    for ax, when in zip(panels, (2.0, 65.0, 75.0)):
        (k,) = np.flatnonzero(np.isclose(tr["t"], when, rtol=0, atol=1e-9))
        lines, points = _collections(ax)
        agents, obstacles = points
        np.testing.assert_array_equal(agents.get_offsets(), pos[k])
        np.testing.assert_array_equal(obstacles.get_offsets(), obs[k])
        trail, obstacle_trail, links_up, links_down = lines
        assert len(trail.get_segments()) == pos.shape[1]
        for a, seg in enumerate(trail.get_segments()):
            np.testing.assert_array_equal(seg, pos[: k + 1, a])    # the path up to the snapshot, no further
        np.testing.assert_array_equal(obstacle_trail.get_segments()[0], obs[: k + 1, 0])
        # a link is down while any of its arcs is (worked out here from the arcs)
        down = [not all(up[k][e] for e in range(len(link_of_arc)) if link_of_arc[e] == li) for li in range(len(pairs))]
        expect_up = [pos[k][list(p)] for p, d in zip(pairs, down) if not d]
        expect_down = [pos[k][list(p)] for p, d in zip(pairs, down) if d]
        assert len(links_up.get_segments()) == len(expect_up) and len(links_down.get_segments()) == len(expect_down)
        for got, want in zip(links_up.get_segments() + links_down.get_segments(), expect_up + expect_down):
            np.testing.assert_array_equal(got, want)
        any_down |= any(down)
        labels = [t for t in ax.texts if t.get_text().isdigit()]
        assert [t.get_text() for t in labels] == [str(a + 1) for a in range(pos.shape[1])]
        np.testing.assert_array_equal([t.xy for t in labels], pos[k])
    assert any_down                                   # the 65 s panel shows broken links in red


def test_clearance_curve_is_the_nearest_agent_obstacle_distance(drawn):
    figures, tr, m = drawn
    (ax,) = figures["clearance"].axes
    pos, obs = tr["positions"][:, 0], tr["obstacles"][:, 0]
    hand = [min(math.dist(p, o) for p in frame_p for o in frame_o) for frame_p, frame_o in zip(pos, obs)]
    line = ax.lines[0]
    np.testing.assert_array_equal(line.get_xdata(), tr["t"])
    np.testing.assert_allclose(line.get_ydata(), hand, rtol=1e-15, atol=0)
    assert ax.get_title().endswith(f"clearance (min {m['min_clearance']:.3f} m)")
    assert m["min_clearance"] == pytest.approx(min(hand), rel=1e-15)


def test_default_snapshot_during_is_the_frame_with_most_arcs_down(tmp_path, monkeypatch):
    # Without --snapshots the middle panel is the first frame with most arcs down after
    # settling; as many arcs are down there as max_simultaneous_outage says.
    import reformation as rf
    from reformation.outputs.figures import save_figures

    r = rf.simulate(rf.load_scenario("paper-linear", {"simulation.duration": 75.0}))
    tr, m = r.trajectory, r.metrics
    seen = _capture_figures(monkeypatch)
    save_figures(tr, m, tmp_path)
    t, up = tr["t"], tr["up"][:, 0]
    down = (~up).sum(axis=1)
    k = next(k for k in range(len(t)) if t[k] >= m["settle_time"] and down[k] == max(down[t >= m["settle_time"]]))
    assert down[k] == m["max_simultaneous_outage"] == 2
    panels = [ax for ax in seen["snapshots"].axes if ax.get_title()]
    assert panels[1].get_title() == f"during: t = {t[k]:.1f} s"
    assert panels[2].get_title() == f"after: t = {t[-1]:.1f} s"
    lines, points = _collections(panels[1])
    np.testing.assert_array_equal(points[0].get_offsets(), tr["positions"][k, 0])
    links_down = {int(tr["link_of_arc"][e]) for e in np.flatnonzero(~up[k])}
    assert len(links_down) == 1                                # the two arcs of one two-way link
    np.testing.assert_array_equal(lines[3].get_segments(), [tr["positions"][k, 0][tr["link_pairs"][li]]
                                                           for li in sorted(links_down)])
