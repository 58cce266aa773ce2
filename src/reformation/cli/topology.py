"""``reformation topology INPUT [--format F] [--root K] [--json]`` and ``reformation scenarios``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from reformation.cli.common import integer
from reformation.config.validation import InputError, suggest

__all__ = ["add_topology_parser", "add_scenarios_parser"]

_INPUT = "INPUT must be a built-in scenario, a .toml scenario or an adjacency matrix file"

_FORMATS_HELP = """\
graph files (INPUT that is not a scenario; --format, else the extension decides):
  matrix    .txt .csv .mat .adj or none: rows of 0/1, a_ij = 1 when agent j sends
            to agent i (a row lists what an agent hears); spaces or commas; # comments
  edgelist  .edges .edgelist .el: one arc 'u v' per line, meaning u SENDS TO v
            (u -> v, the entry a_vu: the opposite order of a_ij); agents numbered
            from 1; a third column is a weight and must be 1; a repeated line is one
            arc; '# agents: N' declares N agents (for isolated ones), else N is the
            largest agent number
  adjlist   .adjlist: 'u v1 v2 ...' per line, u sends to each v (networkx's adjlist)
  graphml   .graphml, read by networkx; undirected edges give both arcs
  gml       .gml, read by networkx; undirected edges give both arcs
GraphML and GML nodes 1..N are the agent numbers; other labels are numbered 1..N in
sorted order. Weighted graphs (a weight other than 1) and self loops are refused.
A file with a matrix extension (or none) that starts with '<?xml' or '<graphml' is
read as GraphML, one that starts with 'graph [' as GML.

examples:
  reformation topology paper-linear
  reformation topology ring.edges --root 2
  reformation topology links.txt --format edgelist --json
"""


def _format(text: str) -> str:
    """argparse type of ``--format``: one of the graph formats."""
    from reformation.topology.formats import _check_format

    try:
        return _check_format(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("format ")) from None


def _renumbered(names: tuple[str, ...]) -> str:
    shown = ", ".join(f"{a} = {x!r}" for a, x in enumerate(names[:10], 1))
    more = f" and {len(names) - 10} more" if len(names) > 10 else ""
    return f"  agents                : node labels numbered in sorted order: {shown}{more}"


def _formations_report(s, as_json: bool) -> int:
    """The report of each formation of a scenario with several leaders, its leader the root."""
    from reformation.topology.report import formation_topology_reports
    from reformation.topology.report import report_text

    reports = formation_topology_reports(s)
    if as_json:
        print(json.dumps({"formations": reports}, indent=2))
        return 0
    parts = []
    for r in reports:
        lines = report_text(r, f"{s.name}, formation {r['formation']} (leader agent {r['leader']})").split("\n")
        shown = ", ".join(f"{a} = agent {x}" for a, x in enumerate(r["agents"], 1))
        lines.insert(1, f"  agents                : this formation's agents numbered from 1: {shown}")
        parts.append("\n".join(lines))
    print("\n\n".join(parts))
    return 0


def _cmd_topology(args) -> int:
    from reformation.config.scenario import builtin_names, load_scenario
    from reformation.topology.formats import read_graph
    from reformation.topology.formats import Graph
    from reformation.topology.report import graph_report, report_text

    src = args.input
    if not src.strip():
        raise InputError(f"{_INPUT}; got {src!r}")
    names = None
    if args.format is None and (src in builtin_names() or src.endswith(".toml")):
        s = load_scenario(src)
        if args.root is None and len(s.agents.leaders) > 1:        # several formations: one report per leader
            return _formations_report(s, args.json)
        graph, default_root, label = Graph(s.agents.count, s.formation.arc_array(), label=s.name), s.agents.leader_index + 1, s.name
    else:
        if not Path(src).exists():
            raise InputError(f"{_INPUT}; got {src!r}{suggest(src, builtin_names()) if args.format is None else ''}")
        graph = read_graph(src, args.format)
        default_root, label, names = 1, graph.label, graph.names
    root = args.root if args.root is not None else default_root
    report = graph_report(graph, root)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        lines = report_text(report, label).split("\n")
        if names is not None:                       # which node each agent number is, under the title
            lines.insert(1, _renumbered(names))
        print("\n".join(lines))
    return 0


def _cmd_scenarios(args) -> int:
    from reformation.config.scenario import builtin_names, load_scenario

    names = builtin_names()
    width = max(len(n) for n in names)
    for n in names:
        print(f"{n:<{width}}  {load_scenario(n).description}")
    return 0


def add_scenarios_parser(subparsers):
    """Register ``reformation scenarios``; returns its parser."""
    s = subparsers.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=_cmd_scenarios)
    return s


def add_topology_parser(subparsers):
    """Register ``reformation topology``; returns its parser."""
    t = subparsers.add_parser("topology", help="Theorem 2 resilience analysis of a formation graph",
                              description="Theorem 2 resilience of a communication graph: how many broken arcs\n"
                                          "it takes before some agent stops hearing the root (docs/topology.md).",
                              epilog=_FORMATS_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    t.add_argument("input", help="a scenario (built-in name or TOML path) or a graph file (formats below)")
    t.add_argument("--format", type=_format, metavar="{matrix,edgelist,adjlist,graphml,gml}",
                   help="read INPUT as a graph file of this format (default: from the extension; "
                        "'u v' in an edge list means u sends to v)")
    t.add_argument("--root", type=integer(), help="root agent, numbered from 1 (default: the scenario's leader, or 1)")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=_cmd_topology)
    return t
