"""formation.graph: a scenario's graph from a graph file, read relative to the scenario file."""

from __future__ import annotations

import networkx as nx
import numpy as np

from errors import one_line_error
from reformation import load_scenario
from reformation.outputs.save import scenario_toml


def scenario_with(tmp_path, formation_lines: str, name: str = "mine.toml"):
    text = scenario_toml(load_scenario("paper-linear"))
    start = text.index("[formation]")
    end = text.index("\n[", start + 1)
    text = text[:start] + "[formation]\ngain = 1.0\n" + formation_lines + text[end:]
    folder = tmp_path / "scenarios"
    folder.mkdir(exist_ok=True)
    (folder / name).write_text(text)
    return folder / name


def test_an_edge_list_beside_the_scenario(tmp_path, monkeypatch):
    path = scenario_with(tmp_path, 'graph = "ring.edges"\n')
    # u v: u sends to v. The leader 5 sends to 1 and 3; a two-way ring 1-2-3-4
    (path.parent / "ring.edges").write_text("5 1\n5 3\n1 2\n2 1\n2 3\n3 2\n3 4\n4 3\n4 1\n1 4\n")
    monkeypatch.chdir(tmp_path)                                     # not the scenario's folder
    s = load_scenario(path)
    expected = sorted([(0, 4), (2, 4), (1, 0), (0, 1), (2, 1), (1, 2), (3, 2), (2, 3), (0, 3), (3, 0)])  # (i, j): j sends to i
    assert sorted(map(tuple, s.formation.arc_array().tolist())) == expected
    A = s.adjacency_matrix()
    assert A[0, 4] == 1 and A[4, 0] == 0                            # 5 sends to 1, not the reverse
    back = tmp_path / "resolved.toml"
    back.write_text(scenario_toml(s))
    np.testing.assert_array_equal(load_scenario(back).adjacency_matrix(), A)   # the resolved file holds the arcs


def test_a_graphml_graph(tmp_path):
    path = scenario_with(tmp_path, 'graph = "g.graphml"\n')
    g = nx.DiGraph([(5, 1), (5, 3), (1, 2), (2, 1), (2, 3), (3, 2), (3, 4), (4, 3), (4, 1), (1, 4)])
    nx.write_graphml(g, path.parent / "g.graphml")
    s = load_scenario(path)
    assert s.adjacency_matrix()[0, 4] == 1 and s.adjacency_matrix().sum() == 10


def test_bad_graph_entries_get_one_line(tmp_path):
    path = scenario_with(tmp_path, 'graph = "nowhere.edges"\n')
    assert "formation.graph must name an existing graph file; got 'nowhere.edges'" in one_line_error(
        lambda: load_scenario(path))
    both = scenario_with(tmp_path, 'graph = "g.edges"\narcs = [[1, 5]]\n', "both.toml")
    (both.parent / "g.edges").write_text("5 1\n")
    assert "instead of adjacency and arcs" in one_line_error(lambda: load_scenario(both))
    empty = scenario_with(tmp_path, 'graph = ""\n', "empty.toml")
    assert "formation.graph must be a path" in one_line_error(lambda: load_scenario(empty))
