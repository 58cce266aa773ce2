"""Graph files (reformation.topology.formats) and ``reformation topology`` on them.

Convention under test: ``a_ij = 1`` when agent j sends to agent i; in an edge list the line
``u v`` means u sends to v (the arc u -> v, the entry a_vu). Agents are 1-based in files and
messages, 0-based in :attr:`Graph.arcs` (rows ``(receiver, sender)``).
"""

from __future__ import annotations

import io
import json
import subprocess
import sys

import networkx as nx
import numpy as np
import pytest
from errors import one_line_error
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reformation.cli.main import main
from reformation.config.validation import InputError
from reformation.topology.formats import (
    Graph,
    graph_from_networkx,
    read_graph,
    sniff_format,
)
from reformation.topology.report import analyze_topology, report_text, topology_report


def arcs_of(*pairs):
    """Graph.arcs expected from arcs written ``(sender u, receiver v)``, 1-based: rows (v-1, u-1), sorted."""
    return sorted([v - 1, u - 1] for u, v in pairs)


def one_error_line(err: str) -> str:
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith("reformation: error: ") and "Traceback" not in err, err
    return err[len("reformation: error: "):-1]


@pytest.fixture
def here(tmp_path, monkeypatch):
    """Work in tmp_path, so the files are named as a user names them (``g.edges``)."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


# --- each format, against a hand-written arc list -----------------------------------------

# The same graph in every format: 5 agents, 1 -> 2, 2 -> 3, 3 -> 1, 1 -> 3, 2 -> 4; agent 5 isolated.
ARCS = [(1, 2), (2, 3), (3, 1), (1, 3), (2, 4)]
GRAPHML = """<?xml version='1.0' encoding='utf-8'?>
<graphml xmlns="http://graphml.graphdrawing.org/xmlns">
  <graph edgedefault="directed">
    <node id="1"/><node id="2"/><node id="3"/><node id="4"/><node id="5"/>
    <edge source="1" target="2"/><edge source="2" target="3"/><edge source="3" target="1"/>
    <edge source="1" target="3"/><edge source="2" target="4"/>
  </graph>
</graphml>
"""
GML = """graph [
  directed 1
  node [ id 10 label "1" ]
  node [ id 11 label "2" ]
  node [ id 12 label "3" ]
  node [ id 13 label "4" ]
  node [ id 14 label "5" ]
  edge [ source 10 target 11 ]
  edge [ source 11 target 12 ]
  edge [ source 12 target 10 ]
  edge [ source 10 target 12 ]
  edge [ source 11 target 13 ]
]
"""
FILES = {
    # a row lists what an agent hears: row 3 = agent 3 hears 1 and 2
    "g.txt": "# agents 1..5\n0 0 1 0 0\n1 0 0 0 0\n1,1,0,0,0   # agent 3 hears 1 and 2\n\n0 1 0 0 0\n0 0 0 0 0\n",
    "g.edges": "# agents: 5\n1 2\n2 3 1\n3 1 {}\n1 3 {'weight': 1}\n# a comment\n\n2 4   # trailing comment\n1 2\n",
    "g.el": "# agents: 5\n1,2\n2,3\n3,1\n1,3\n2,4\n",
    "g.adjlist": "#-c\n# GMT\n1 2 3\n2 3 4\n3 1\n4\n5\n",
    "g.graphml": GRAPHML,
    "g.gml": GML,
}


@pytest.mark.parametrize("name", FILES)
def test_each_format_reads_the_hand_written_arcs(name, here):
    (here / name).write_text(FILES[name])
    g = read_graph(name)
    assert isinstance(g, Graph) and g.label == name
    assert g.n == 5 and g.arcs.tolist() == arcs_of(*ARCS)
    assert g.arcs.dtype == np.int64 and g.arcs.shape == (5, 2) and not g.arcs.flags.writeable
    A = g.dense()
    assert A.dtype == np.int8 and A[2, 0] == 1 and A[0, 2] == 1 and A[1, 0] == 1 and A[0, 1] == 0   # a_31, a_13, a_21


@pytest.mark.parametrize("fmt, text", [("edgelist", "1 2\n"), ("adjlist", "1 2\n"), ("matrix", "0 0\n1 0\n")])
def test_u_v_means_u_sends_to_v(fmt, text, here):
    (here / "g").write_text(text)
    g = read_graph("g", format=fmt)
    assert g.arcs.tolist() == [[1, 0]] and g.dense().tolist() == [[0, 0], [1, 0]]   # a_21 = 1: 1 -> 2
    assert analyze_topology(g, root=1)["reaches_all"] is True
    assert analyze_topology(g, root=2)["reaches_all"] is False


def test_an_edge_list_merges_repeated_lines_and_counts_agents(here):
    (here / "g.edges").write_text("1 2\n1 2\n2 1\n")
    g = read_graph("g.edges")
    assert g.n == 2 and g.arcs.tolist() == [[0, 1], [1, 0]]
    (here / "h.edges").write_text("3 7\n")                      # N = the largest agent number
    assert read_graph("h.edges").n == 7
    (here / "i.edges").write_text("# Agents : 9\n")              # no arcs, 9 isolated agents
    assert read_graph("i.edges").n == 9 and read_graph("i.edges").arcs.shape == (0, 2)


def test_format_overrides_the_extension_and_is_checked(here):
    (here / "g.txt").write_text("1 2\n2 3\n3 1\n")
    assert read_graph("g.txt", format="edgelist").arcs.tolist() == arcs_of((1, 2), (2, 3), (3, 1))
    assert read_graph("g.txt", format="EdgeList").n == 3
    assert "did you mean 'edgelist'" in one_line_error(read_graph, "g.txt", format="edges")
    assert "did you mean 'graphml'" in one_line_error(read_graph, "g.txt", format="xml")


# --- round trips through networkx's writers -----------------------------------------------

def random_digraph(seed: int) -> nx.DiGraph:
    """A random directed graph on agents 1..N, some strongly connected, some not, some with isolated agents."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 9))
    G = nx.gnp_random_graph(n, float(rng.uniform(0.2, 0.7)), seed=seed, directed=True)
    return nx.relabel_nodes(G, {v: v + 1 for v in G})


def write(G, fmt: str, path):
    if fmt == "edgelist":
        buf = io.BytesIO()
        nx.write_edgelist(G, buf, data=False)
        path.write_bytes(f"# agents: {G.number_of_nodes()}\n".encode() + buf.getvalue())
    elif fmt == "edgelist-data":                        # networkx's default: 'u v {}'
        buf = io.BytesIO()
        nx.write_edgelist(G, buf)
        path.write_bytes(f"# agents: {G.number_of_nodes()}\n".encode() + buf.getvalue())
    elif fmt == "adjlist":
        nx.write_adjlist(G, path)
    elif fmt == "graphml":
        nx.write_graphml(G, path)
    elif fmt == "gml":
        nx.write_gml(G, path)
    elif fmt == "matrix":
        A = nx.to_numpy_array(G, nodelist=range(1, G.number_of_nodes() + 1), dtype=int).T
        np.savetxt(path, A, fmt="%d")


EXT = {"edgelist": ".edges", "edgelist-data": ".edgelist", "adjlist": ".adjlist", "graphml": ".graphml",
       "gml": ".gml", "matrix": ".txt"}


@pytest.mark.parametrize("fmt", list(EXT))
@pytest.mark.parametrize("seed", range(6))
def test_a_graph_written_by_networkx_reads_back_to_the_same_report(fmt, seed, tmp_path):
    G = random_digraph(seed)
    path = tmp_path / f"g{EXT[fmt]}"
    write(G, fmt, path)
    g = read_graph(path)
    n = G.number_of_nodes()
    dense = nx.to_numpy_array(G, nodelist=range(1, n + 1), dtype=int).T     # a_ij = 1 for the edge j -> i
    assert g.n == n and np.array_equal(g.dense(), dense)
    for root in (1, n):
        direct = analyze_topology(G, root=root)
        assert analyze_topology(g, root=root) == direct == topology_report(dense, root)


@pytest.mark.parametrize("fmt", ["graphml", "gml"])
def test_an_undirected_graph_written_by_networkx_gives_both_arcs(fmt, tmp_path):
    G = nx.relabel_nodes(nx.gnp_random_graph(7, 0.4, seed=3), lambda v: v + 1)
    path = tmp_path / f"u.{fmt}"
    write(G, fmt, path)
    g = read_graph(path)
    assert np.array_equal(g.dense(), g.dense().T)
    assert g.arcs.tolist() == arcs_of(*G.edges, *[(v, u) for u, v in G.edges])
    assert analyze_topology(g) == analyze_topology(G) == analyze_topology(G.to_directed())


def test_undirected_graphml_by_hand_gives_both_arcs(here):
    undirected = GRAPHML.replace('"directed"', '"undirected"')
    (here / "u.graphml").write_text(undirected.replace('<edge source="3" target="1"/>', ''))
    g = read_graph("u.graphml")
    links = [(1, 2), (2, 3), (1, 3), (2, 4)]
    assert g.arcs.tolist() == arcs_of(*links, *[(v, u) for u, v in links])
    assert topology_report(g.dense(), 1)["undirected"] is True
    # 3 -- 1 and 1 -- 3 are two parallel edges of an undirected multigraph: refused, not merged
    (here / "p.graphml").write_text(undirected)
    assert one_line_error(read_graph, "p.graphml") == ("p.graphml: parallel edges are not supported (an adjacency "
                                                       "entry is 0 or 1); got 2 edges agent 1 -- agent 3")


# --- networkx graphs: numbering, undirected, refusals ------------------------------------

def test_networkx_node_labels_become_agent_numbers():
    g = graph_from_networkx(nx.DiGraph([("b", "a"), ("c", "b")]))     # sorted: a = 1, b = 2, c = 3
    assert g.arcs.tolist() == arcs_of((2, 1), (3, 2)) and g.names == ("a", "b", "c")
    g = graph_from_networkx(nx.DiGraph([(0, 1), (1, 2)]))            # numbered from 0: the same order
    assert g.arcs.tolist() == arcs_of((1, 2), (2, 3)) and g.names == ("0", "1", "2")
    g = graph_from_networkx(nx.DiGraph([("10", "9"), ("2", "1")]))  # strings of numbers, by value
    assert g.n == 4 and g.names == ("1", "2", "9", "10") and g.arcs.tolist() == arcs_of((4, 3), (2, 1))
    G = nx.DiGraph([(3, 1)])
    G.add_node(2)
    assert graph_from_networkx(G).names is None                      # nodes 1..N are the agents


def test_analyze_topology_takes_an_undirected_networkx_graph():
    ring = nx.cycle_graph([1, 2, 3, 4])
    r = analyze_topology(ring)
    assert r["undirected"] is True and r["fixed_root_resilience"] == 1
    assert r == analyze_topology(ring.to_directed()) == analyze_topology(graph_from_networkx(ring))


def test_weighted_graphs_are_refused(here):
    cases = [
        ("w.edges", "1 2\n2 3 0.5\n", "w.edges line 2: arc weights must be 1 (weighted graphs are not supported); "
                                      "got '0.5' on the arc 2 -> 3"),
        ("w0.edges", "1 2 0\n", "w0.edges line 1: arc weights must be 1"),
        ("wd.edges", "1 2 {'weight': 2.5}\n", "wd.edges line 1: arc weights must be 1 (weighted graphs are not "
                                              "supported); got 2.5 on the arc 1 -> 2"),
    ]
    for name, text, needle in cases:
        (here / name).write_text(text)
        assert needle in one_line_error(read_graph, name)
    G = nx.DiGraph()
    G.add_edge(1, 2, weight=3)
    nx.write_graphml(G, here / "w.graphml")
    nx.write_gml(G, here / "w.gml")
    for name in ("w.graphml", "w.gml"):
        msg = one_line_error(read_graph, name)
        assert msg.startswith(f"{name}: edge weights must be 1 (weighted graphs are not supported); got weight 3")
        assert "agent 1 -> agent 2" in msg
    assert "weighted graphs are not supported" in one_line_error(analyze_topology, G)
    G.edges[1, 2]["weight"] = 1.0                                    # weight 1 is no weight
    assert graph_from_networkx(G).arcs.tolist() == [[1, 0]]


# --- errors: one line, the file, 1-based lines and agents -----------------------------------

ERRORS = [
    ("g.edges", "1 2\n\n# comment\n0 3\n", "g.edges line 4: agent numbers must be integers >= 1; got '0'"),
    ("g.edges", "1 2\n2 x\n", "g.edges line 2: agent numbers must be integers >= 1; got 'x'"),
    ("g.edges", "1 2.0\n", "g.edges line 1: agent numbers must be integers >= 1; got '2.0'"),
    ("g.edges", "1 2\n3 3\n", "g.edges line 2: an agent cannot send to itself (no self loops); got the arc 3 -> 3"),
    ("g.edges", "# agents: 3\n1 2\n2 4\n", "g.edges line 3: agent numbers must be <= 3 (the '# agents: 3' of line 1); "
                                           "got 4"),
    ("g.edges", "# agents: none\n1 2\n", "g.edges line 1: '# agents: N' needs an integer N >= 1; got 'none'"),
    ("g.edges", "# agents: 3\n# agents: 4\n", "g.edges line 2: '# agents: N' may be given once; got it on lines 1 and 2"),
    ("g.edges", "1 2\n5\n", "g.edges line 2: an edge-list line must be 'u v' (u sends to v) or 'u v weight'; "
                            "got 1 column '5' (an isolated agent?"),
    ("g.edges", "0 1 1 0\n", "g.edges line 1: an edge-list line must be 'u v' (u sends to v) or 'u v weight'; "
                             "got 4 columns '0 1 1 0' (a row of an adjacency matrix? use --format matrix)"),
    ("g.edges", "# only comments\n\n", "g.edges: an edge list must hold at least one arc 'u v' or an '# agents: N' line"),
    ("g.edges", "1 2 {'weight': \n", "g.edges line 1: the third column must be a weight or a networkx attribute dict"),
    ("g.edges", "1 2\n2 20000000\n", "g.edges line 2: agent numbers must be <= 1000000 (the most agents a graph may have); "
                                    "got 20000000"),
    ("g.edges", "1 2\n2 " + "9" * 40 + "\n", "g.edges line 2: agent numbers must be <= 1000000"),
    ("g.edges", "# agents: 1000001\n", "g.edges line 1: '# agents: N' needs N <= 1000000"),
    ("g.adjlist", "1 2\n2 3 2\n", "g.adjlist line 2: an agent cannot send to itself (no self loops); got agent 2 in "
                                  "its own list"),
    ("g.adjlist", "1 2\n2 -1\n", "g.adjlist line 2: agent numbers must be integers >= 1; got '-1'"),
    ("g.txt", "0 1\n1 0 1\n", "g.txt line 2: every row of an adjacency matrix must have 2 entries, as line 1 has; got 3"),
    ("g.txt", "# c\n0 1 0\n2 0 0\n0 0 0\n", "g.txt line 3, column 1: adjacency entries must be 0 or 1; got 2 "
                                            "(a_2,1: agent 1 -> agent 2)"),
    ("g.txt", "0 1 0\n1 0 x\n0 0 0\n", "g.txt line 2, column 3: adjacency entries must be 0 or 1; got 'x'"),
    ("g.txt", "0 1 0\n1 1 0\n0 0 0\n", "g.txt line 2, column 2: an agent cannot send to itself (the diagonal must be 0: "
                                       "no self loops); got 1 for agent 2"),
    ("g.txt", "# nothing\n", "g.txt: an adjacency matrix must have at least one row of 0/1; got none"),
    ("g.gml", "graph [ directed 1 node [ id 1 ] edge [ source 1 target ", "g.gml: not a valid GML file ("),
    ("g.graphml", GRAPHML[:200], "g.graphml: not a valid GraphML file ("),
    ("g.graphml", GRAPHML.replace('target="4"', 'target="2"'), "g.graphml: an agent cannot send to itself (no self "
                                                               "loops); got a self loop on agent 2"),
    ("g.graphml", GRAPHML.replace('<edge source="2" target="4"/>', '<edge source="1" target="2"/>'),
     "g.graphml: parallel edges are not supported (an adjacency entry is 0 or 1); got 2 edges agent 1 -> agent 2"),
    ("g.graphml", '<graphml xmlns="http://graphml.graphdrawing.org/xmlns"><graph edgedefault="directed"/></graphml>',
     "g.graphml: a graph must have at least one agent; got no nodes"),
]


@pytest.mark.parametrize("name, text, needle", ERRORS, ids=[f"{n}:{e.split(': ', 1)[1][:40]}" for n, _, e in ERRORS])
def test_errors_are_one_line_with_the_file_line_and_agents_from_1(name, text, needle, here):
    (here / name).write_text(text)
    assert needle in one_line_error(read_graph, name)


def test_named_nodes_are_named_in_errors(here):
    G = nx.DiGraph([("x", "y"), ("y", "y")])
    nx.write_graphml(G, here / "n.graphml")
    assert one_line_error(read_graph, "n.graphml") == ("n.graphml: an agent cannot send to itself (no self loops); "
                                                       "got a self loop on agent 2 ('y')")


def test_graphs_too_big_to_analyze_are_refused_not_allocated(tmp_path):
    assert "at most 1000000 agents; got 2000000" in one_line_error(Graph, 2_000_000, [])
    wide = tmp_path / "wide.txt"
    wide.write_text(" ".join(["0"] * 10_001) + "\n")
    assert "at most 10000 columns (agents; an edge list has no such limit); got 10001" in one_line_error(read_graph, wide)
    assert "shape (M, 2); got shape (4,)" in one_line_error(Graph, 3, [1, 2, 0, 1])
    assert "shape (M, 2); got list" in one_line_error(Graph, 3, [[1, 2], [0]])
    assert "no self loops); got agent 2" in one_line_error(Graph, 3, [[1, 1]])
    assert "arcs must join agents 1..3" in one_line_error(Graph, 3, [[3, 0]])


def test_files_that_are_not_text_or_not_there(here):
    (here / "b.txt").write_bytes(b"0 1\n1 \xff\n")
    assert one_line_error(read_graph, "b.txt") == "b.txt line 2: a graph file must be UTF-8 text; got the byte 0xff"
    (here / "m.mat").write_bytes(b"MATLAB 5.0 MAT-file\x00\x9c")
    assert "save the matrix as text" in one_line_error(read_graph, "m.mat")
    assert one_line_error(read_graph, "nope.edges").startswith("nope.edges: the graph file cannot be read (No such file")
    assert "cannot be read" in one_line_error(read_graph, here)                 # a folder


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fmt=st.sampled_from(["matrix", "edgelist", "adjlist", "graphml", "gml"]),
       text=st.one_of(st.text(alphabet="01 2,#\n-x.{}'ae:", max_size=60),
                      st.sampled_from([GRAPHML, GML, FILES["g.edges"]]).flatmap(
                          lambda t: st.integers(0, len(t)).map(lambda k: t[:k]))))
def test_any_text_is_a_graph_or_one_line(fmt, text, tmp_path):
    path = tmp_path / "f"
    path.write_text(text)
    try:
        g = read_graph(path, format=fmt)
    except InputError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(path)), str(exc)
    else:
        assert g.n >= 1 and g.dense().shape == (g.n, g.n) and not np.diag(g.dense()).any()


# --- an edge list read as a matrix, GraphML sniffed ---------------------------------------

@pytest.mark.parametrize("text, needle", [
    ("1 2\n2 3\n3 4\n4 1\n", "g.txt: an adjacency matrix must be square; got 4 rows of 2 entries"),
    ("1 2 1\n2 3 1\n3 1 1\n1 3 1\n", "g.txt: an adjacency matrix must be square; got 4 rows of 3 entries"),
    ("1 2\n2 1\n", "g.txt line 1, column 2: adjacency entries must be 0 or 1; got 2"),     # square, by chance
    ("1 2\n2 3 1\n", "g.txt line 2: every row of an adjacency matrix must have 2 entries"),
])
def test_an_edge_list_read_as_a_matrix_suggests_the_edgelist_format(text, needle, here):
    (here / "g.txt").write_text(text)
    msg = one_line_error(read_graph, "g.txt")
    assert needle in msg and msg.endswith("use --format edgelist")
    assert "shape" not in msg
    assert read_graph("g.txt", format="edgelist").n >= 2


@pytest.mark.parametrize("name", ["g.txt", "g.csv", "g", "g.xml", "g.dat"])
def test_graphml_and_gml_are_sniffed_when_the_extension_does_not_decide(name, here):
    (here / name).write_text(GRAPHML)
    assert read_graph(name).arcs.tolist() == arcs_of(*ARCS)
    (here / name).write_text("# made by hand\n\n" + GML)
    assert read_graph(name).arcs.tolist() == arcs_of(*ARCS)
    assert sniff_format("0 1\n1 0\n") is None and sniff_format(b"\xef\xbb\xbf <graphml>") == "graphml"


def test_broken_graphml_in_a_txt_file_says_graphml_not_float(here):
    (here / "g.txt").write_text(GRAPHML[:150])
    msg = one_line_error(read_graph, "g.txt")
    assert msg.startswith("g.txt: not a valid GraphML file (") and "line 4" in msg and "float" not in msg
    (here / "h.txt").write_text(GRAPHML)
    msg = one_line_error(read_graph, "h.txt", format="matrix")                  # forced: a hint
    assert msg.endswith("the file looks like GraphML: use --format graphml") and "float" not in msg
    (here / "h.gml").write_text(GML)
    assert one_line_error(read_graph, "h.gml", format="edgelist").endswith("the file looks like GML: use --format gml")


# --- the text report of a graph that is not resilient ---------------------------------------

def test_a_disconnected_graph_reads_as_not_resilient():
    # 7 agents; 1 -> 2 -> 3, 1 -> 5 -> 6, and 7 -> 4: agents 4 and 7 never hear 1
    g = graph_from_networkx(nx.DiGraph([(1, 2), (2, 3), (1, 5), (5, 6), (7, 4)]))
    r = topology_report(g.dense(), 1)
    assert r["fixed_root_resilience"] == r["link_resilience"] == r["any_root_resilience"] == -1      # JSON: -1
    text = report_text(r, "g.edges")
    assert "  fixed-root resilience : not resilient: agents 4 and 7 never hear agent 1\n" in text
    assert "  link resilience       : not resilient: agents 4 and 7 never hear agent 1\n" in text
    assert "  any-root resilience   : not resilient: no agent reaches all the others" in text
    assert "  weakest cut           : none needed: agents 4 and 7 are cut off already" in text
    assert "-1" not in text and "after any -1" not in text


def test_not_resilient_lists_ten_agents_then_how_many_more():
    A = Graph(15, [[1, 0]]).dense()                                                   # 1 -> 2 only
    text = report_text(topology_report(A, 1), "x")
    assert "not resilient: agents 3, 4, 5, 6, 7, 8, 9, 10, 11, 12 and 3 more never hear agent 1" in text
    text = report_text(topology_report(Graph(3, [[1, 0]]).dense(), 1), "x")
    assert "not resilient: agent 3 never hears agent 1" in text


def test_only_the_lines_that_fail_say_not_resilient():
    # 2 -> 1, 2 -> 3: root 1 reaches nobody, but agent 2 roots a spanning tree (any-root 0)
    r = analyze_topology(nx.DiGraph([(2, 1), (2, 3)]), root=1)
    assert r["fixed_root_resilience"] == -1 and r["any_root_resilience"] == 0
    text = report_text(r, "x")
    assert "fixed-root resilience : not resilient: agents 2 and 3 never hear agent 1" in text
    assert "any-root resilience   : 0  (some spanning tree, any root, survives)" in text


def test_the_json_report_keeps_its_keys_and_minus_one():
    r = topology_report(Graph(3, [[1, 0]]).dense(), 1)
    assert list(r) == ["n_agents", "root", "undirected", "reaches_all", "fixed_root_resilience", "any_root_resilience",
                       "link_resilience", "min_cut", "cut_off", "min_link_cut", "link_cut_off", "certificate",
                       "theorem2", "step_bound_gershgorin", "step_bound_spectral", "warnings"]
    assert (r["fixed_root_resilience"], r["link_resilience"], r["any_root_resilience"]) == (-1, -1, -1)
    assert r["cut_off"] == [3] and r["min_cut"] == []


# --- the command line ---------------------------------------------------------------------

RING = "# a bidirectional ring of 4\n1 2\n2 1\n2 3\n3 2\n3 4\n4 3\n4 1\n1 4\n"


def test_cli_reads_an_edge_list(here, capsys):
    (here / "ring.edges").write_text(RING)
    assert main(["topology", "ring.edges"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("topology of ring.edges: 4 agents, root 1, undirected\n")
    assert "fixed-root resilience : 1  (after any 1 arc deletion every agent still hears agent 1)" in out
    assert main(["topology", "ring.edges", "--json", "--root", "3"]) == 0
    assert json.loads(capsys.readouterr().out) == analyze_topology(nx.cycle_graph([1, 2, 3, 4]), root=3)


@pytest.mark.parametrize("fmt, name, text", [
    ("edgelist", "links.txt", RING),
    ("adjlist", "links.txt", "1 2 4\n2 1 3\n3 2 4\n4 3 1\n"),
    ("matrix", "links.edges", "0 1 0 1\n1 0 1 0\n0 1 0 1\n1 0 1 0\n"),
    ("graphml", "links", "\n".join(nx.generate_graphml(nx.cycle_graph([1, 2, 3, 4])))),
    ("gml", "links.toml", "\n".join(nx.generate_gml(nx.cycle_graph([1, 2, 3, 4])))),     # --format beats .toml
])
def test_cli_format_option(fmt, name, text, here, capsys):
    (here / name).write_text(text)
    assert main(["topology", name, "--format", fmt, "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == analyze_topology(nx.cycle_graph([1, 2, 3, 4]))


def test_cli_refusals_are_one_line(here, capsys):
    (here / "g.txt").write_text("1 2\n2 3\n3 1\n")
    assert main(["topology", "g.txt"]) == 2
    msg = one_error_line(capsys.readouterr().err)
    assert msg.startswith("g.txt: an adjacency matrix must be square") and msg.endswith("use --format edgelist")
    assert main(["topology", "g.txt", "--format", "edgelist"]) == 0
    capsys.readouterr()
    assert main(["topology", "g.txt", "--format", "csv"]) == 2
    assert one_error_line(capsys.readouterr().err) == ("--format must be one of matrix, edgelist, adjlist, graphml, "
                                                       "gml; got 'csv'; did you mean 'matrix'?")
    (here / "g.edges").write_text("1 2\n2 0\n")
    assert main(["topology", "g.edges"]) == 2
    assert one_error_line(capsys.readouterr().err) == "g.edges line 2: agent numbers must be integers >= 1; got '0'"
    assert main(["topology", "missing.edges", "--format", "edgelist"]) == 2
    assert one_error_line(capsys.readouterr().err).startswith("INPUT must be")
    (here / "ok.edges").write_text("1 2\n")
    assert main(["topology", "ok.edges", "--root", "3"]) == 2
    assert one_error_line(capsys.readouterr().err) == "root must be an agent number between 1 and 2; got 3"


def test_cli_names_renumbered_nodes(here, capsys):
    nx.write_graphml(nx.DiGraph([("leader", "b"), ("b", "c")]), here / "named.graphml")
    assert main(["topology", "named.graphml", "--root", "2"]) == 0
    out = capsys.readouterr().out
    assert "node labels numbered in sorted order: 1 = 'b', 2 = 'c', 3 = 'leader'" in out
    assert main(["topology", "named.graphml", "--json"]) == 0
    assert "names" not in json.loads(capsys.readouterr().out)


def test_cli_scenarios_are_unchanged(capsys):
    assert main(["topology", "paper-broken", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["root"] == 5 and r["fixed_root_resilience"] == 0 and r["min_cut"] == [[3, 5]]


def test_cli_help_explains_the_formats_and_the_convention(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["topology", "--help"])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    for word in ("--format", "matrix", "edgelist", "adjlist", "graphml", "gml", "a_ij = 1 when agent j sends",
                 "u SENDS TO v", "# agents: N", ".edges", ".graphml"):
        assert word in out, word


# --- a closed stdout -------------------------------------------------------------------------

def big_edges(path, n=60):
    """A band graph (each agent talks both ways with its 2 nearest on either side): a long report."""
    path.write_text("".join(f"{i} {j}\n" for i in range(1, n + 1) for j in range(1, n + 1) if i != j and abs(i - j) <= 2))


def test_head_on_an_edge_list_report_ends_quietly(tmp_path):
    big_edges(tmp_path / "big.edges")
    proc = subprocess.Popen([sys.executable, "-m", "reformation.cli", "topology", "big.edges"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    head = subprocess.run(["head", "-2"], stdin=proc.stdout, capture_output=True)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert head.stdout.decode().startswith("topology of big.edges: 60 agents, root 1, undirected\n")
    assert head.stdout.count(b"\n") == 2
    assert proc.returncode in (0, 141) and "Traceback" not in err and err == ""


@pytest.mark.parametrize("extra", [[], ["--json"]])
def test_a_closed_stdout_on_a_graph_file_exits_141(extra, tmp_path):
    import os

    big_edges(tmp_path / "big.edges")
    r, w = os.pipe()
    os.close(r)                                         # `| head -0`, made certain
    try:
        proc = subprocess.run([sys.executable, "-m", "reformation.cli", "topology", "big.edges", *extra], stdout=w,
                              stderr=subprocess.PIPE, text=True, cwd=tmp_path, timeout=120)
    finally:
        os.close(w)
    assert (proc.returncode, proc.stderr) == (141, "")
