"""``reformation topology INPUT [--root K] [--json]`` and ``reformation scenarios``."""

from __future__ import annotations

import json
from pathlib import Path

from reformation.cli.common import integer
from reformation.config.validation import InputError

__all__ = ["add_topology_parser", "add_scenarios_parser"]

_INPUT = "INPUT must be a built-in scenario, a .toml scenario or an adjacency matrix file"


def _read_matrix(path: Path):
    import numpy as np

    if not path.is_file():
        raise InputError(f"{_INPUT}; got {str(path)!r}")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{_INPUT} that can be read; got {str(path)!r} ({getattr(exc, 'strerror', None) or exc})") from None
    rows = [line.replace(",", " ").split() for line in text.splitlines()]
    rows = [r for r in rows if r and not r[0].startswith("#")]
    try:
        mat = [[float(x) for x in r] for r in rows]
    except ValueError as exc:
        raise InputError(f"adjacency file {str(path)!r} must hold rows of 0/1 numbers; {exc}") from None
    if len({len(r) for r in mat}) > 1:
        raise InputError(f"adjacency file {str(path)!r} must have rows of equal length; got lengths {[len(r) for r in mat]}")
    return np.asarray(mat)


def _cmd_topology(args) -> int:
    from reformation.config.scenario import builtin_names, load_scenario
    from reformation.topology.report import report_text, topology_report

    src = args.input
    if not src.strip():
        raise InputError(f"{_INPUT}; got {src!r}")
    if src in builtin_names() or src.endswith(".toml"):
        s = load_scenario(src)
        A, default_root, label = s.adjacency_matrix(), s.agents.leader, s.name
    else:
        A, default_root, label = _read_matrix(Path(src)), 1, src
    root = args.root if args.root is not None else default_root
    report = topology_report(A, root)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(report_text(report, label))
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
    t = subparsers.add_parser("topology", help="Theorem 2 resilience analysis of a formation graph")
    t.add_argument("input", help="scenario (built-in name or TOML path) or adjacency matrix file (rows of 0/1)")
    t.add_argument("--root", type=integer(), help="root agent, numbered from 1 (default: the scenario's leader, or 1)")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=_cmd_topology)
    return t
