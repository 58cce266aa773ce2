"""Command line: thin. Parse, load, run, save.

``reformation run SCENARIO... [--out DIR] [--set KEY=VALUE]... [--law NAME] [--no-figures]``
``reformation scenarios``
``reformation topology INPUT [--root K] [--json]``
``reformation swarm --agents N --obstacles M [--episodes B] [--duration T] [--law NAME] [--out DIR]``

Bad input exits with status 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from reformation.config.scenario import parse_assignments
from reformation.config.validation import InputError

__all__ = ["main"]


def _summary(name: str, m: dict) -> str:
    def f(x, fmt="{:.3f}"):
        return "-" if x is None else (fmt.format(x) if isinstance(x, float) else str(x))

    rows = [
        ("law", m["law"]),
        ("min clearance [m]", f(m["min_clearance"])),
        ("collisions", f(m["collisions"])),
        ("links broken / recovered", f"{m['links_broken']} / {m['links_recovered']}"),
        ("max arcs down at once", f"{m['max_simultaneous_outage']} (tolerated: {m.get('predicted_resilience')})"),
        ("links down at end", f(m["links_down_at_end"])),
        ("extra links", f(m["extra_links"])),
        ("final formation error [m]", f(m["final_formation_error"], "{:.3g}")),
        ("formation restored", "yes" if m["formation_restored"] else "no"),
        ("recovery time [s]", f(m["recovery_time"], "{:.2f}")),
        ("steps (dt)", f"{m['steps']} ({m['dt']:g} s)"),
    ]
    width = max(len(k) for k, _ in rows)
    lines = [f"== {name} =="] + [f"  {k:<{width}}  {v}" for k, v in rows]
    return "\n".join(lines)


def _cmd_run(args) -> int:
    from reformation.config.scenario import load_scenario
    from reformation.outputs.save import save_run
    from reformation.sim import simulate
    from reformation.topology.checks import check_formation

    overrides = parse_assignments(args.set or [])
    scenarios = [load_scenario(src, overrides, law=args.law) for src in args.scenario]   # validate all first
    for s in scenarios:                  # and their graphs (leader reaches all, step bound), before any run
        check_formation(s)
    base = Path(args.out) if args.out else Path("results")
    for s in scenarios:
        out = base if (args.out and len(scenarios) == 1) else base / s.name
        result = simulate(s, progress=sys.stderr.isatty(), record=True)
        metrics = save_run(result, out, extra_metrics=result.analysis)
        if not args.no_figures:
            from reformation.outputs import save_figures

            save_figures(result.trajectory, metrics, out, title=s.name,
                         protection_radius=result.model.law.protection_radius,
                         collision_radius=min((o.collision_radius for o in s.obstacles), default=None),
                         predicted_resilience=result.analysis["predicted_resilience"])
        print(_summary(s.name, metrics))
        print(f"  -> {out}/")
    return 0


def _cmd_swarm(args) -> int:
    import time

    from reformation.studies.episodes import simulate_episodes
    from reformation.outputs.save import atomic_write_bytes
    from reformation.config.scenario import dumps, with_overrides
    from reformation.studies.swarm import lattice_swarm

    for flag, value, low in (("--agents", args.agents, 2), ("--obstacles", args.obstacles, 0),
                             ("--episodes", args.episodes, 1), ("--seed", args.seed, 0)):
        if value < low:
            raise InputError(f"{flag} must be an integer >= {low}; got {value}")
    if not args.duration > 0:
        raise InputError(f"--duration must be > 0 s; got {args.duration}")
    s = lattice_swarm(args.agents, args.obstacles, seed=args.seed, duration=args.duration, law=args.law or "paper")
    if args.set:
        s = with_overrides(s, parse_assignments(args.set))
    t0 = time.perf_counter()
    result = simulate_episodes(s, args.episodes, progress=sys.stderr.isatty())
    elapsed = time.perf_counter() - t0
    steps = s.simulation.steps + 1
    out = Path(args.out) if args.out else Path("results") / s.name
    out.mkdir(parents=True, exist_ok=True)
    summary = {"scenario": s.name, "law": s.avoidance.law, "agents": s.agents.count, "obstacles": len(s.obstacles),
               "episodes": args.episodes, "wall_time_s": elapsed, "ms_per_step": 1e3 * elapsed / steps,
               "episode_metrics": result.episode_metrics}
    atomic_write_bytes(out / "scenario.toml", dumps(s).encode())
    atomic_write_bytes(out / "metrics.json", (json.dumps(summary, indent=1) + "\n").encode())
    for b, m in enumerate(result.episode_metrics):
        print(_summary(f"{s.name} episode {b}", {"law": s.avoidance.law, **m}))
    print(f"  {steps} steps of {args.episodes} x {s.agents.count} agents in {elapsed:.1f} s "
          f"({1e3 * elapsed / steps:.1f} ms per step, set-up and metrics included)")
    print(f"  -> {out}/")
    return 0


def _cmd_scenarios(args) -> int:
    from reformation.config.scenario import builtin_names, load_scenario

    names = builtin_names()
    width = max(len(n) for n in names)
    for n in names:
        print(f"{n:<{width}}  {load_scenario(n).description}")
    return 0


def _read_matrix(path: Path):
    import numpy as np

    if not path.is_file():
        raise InputError(f"INPUT must be a built-in scenario, a .toml scenario or an adjacency matrix file; got {str(path)!r}")
    rows = [line.replace(",", " ").split() for line in path.read_text().splitlines()]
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


def _cmd_audit(args) -> int:
    from reformation.studies.audit import approach_audit

    laws = [x for x in args.laws.split(",") if x]
    results = [approach_audit(law, samples=args.samples, seed=args.seed) for law in laws]
    rows = [r.as_row() for r in results]
    loop_rows = []
    if args.closed_loop:
        from reformation.studies.audit import closed_loop_audit

        loop_rows = closed_loop_audit(laws, encounters=args.closed_loop, seed=args.seed)
    if args.json:
        print(json.dumps({"approach": rows, "closed_loop": loop_rows} if args.closed_loop else rows, indent=2))
        return 0
    print(f"Theorem 1 audit: share of sampled approach configurations (|P| <= R, d_m <= r, P.V > 0) "
          f"in which the push increases d_m ({args.samples} samples, seed {args.seed}, dt 1e-3)")
    width = max(len(r["law"]) for r in rows)
    for r in rows:
        print(f"  {r['law']:<{width}}  {r['share_increased']:7.2%} increase  {r['share_decreased']:7.2%} decrease")
    for law, res in zip(laws, results):
        for cx in res.counterexamples[: args.counterexamples]:
            P, V, u, before, after = cx
            print(f"  counterexample ({law}): P = {tuple(round(float(x), 3) for x in P)}, "
                  f"V = {tuple(round(float(x), 3) for x in V)}, push = {tuple(round(float(x), 3) for x in u)}: "
                  f"d_m {before:.4f} -> {after:.4f}")
    if loop_rows:
        print(f"Closed-loop encounters ({args.closed_loop} per law): share closer than the collision radius")
        for r in loop_rows:
            print("  " + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items()))
    return 0


def _load_plugins(modules: list[str]) -> None:
    import importlib

    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            raise InputError(f"--plugin must name an importable module; got {name!r} ({exc})") from None


def build_parser() -> argparse.ArgumentParser:
    from reformation import __version__

    p = argparse.ArgumentParser(prog="reformation", description="Formation control with moving-obstacle avoidance and topology recovery.")
    p.add_argument("--version", action="version", version=f"reformation {__version__}")
    p.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                   help="import MODULE first (repeatable): a module that registers laws, metrics or dynamics "
                        "(docs/extending.md)")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="simulate scenarios; write metrics, trajectory, resolved scenario and figures")
    r.add_argument("scenario", nargs="+", help="built-in name (see `reformation scenarios`) or TOML path")
    r.add_argument("--out", help="output folder (default results/NAME; with one scenario, DIR itself)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a field, e.g. topology.comm_range=2.5 (TOML value)")
    r.add_argument("--law", help="avoidance law (keeps the parameters it shares with the scenario's law)")
    r.add_argument("--no-figures", action="store_true", help="skip the figures")
    r.set_defaults(func=_cmd_run)
    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=_cmd_scenarios)
    t = sub.add_parser("topology", help="Theorem 2 resilience analysis of a formation graph")
    t.add_argument("input", help="scenario (built-in name or TOML path) or adjacency matrix file (rows of 0/1)")
    t.add_argument("--root", type=int, help="root agent, numbered from 1 (default: the scenario's leader, or 1)")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=_cmd_topology)
    w = sub.add_parser("swarm", help="a large swarm: N agents on a lattice (about 3 links each) crossed by M obstacles")
    w.add_argument("--agents", type=int, required=True, help="N >= 2")
    w.add_argument("--obstacles", type=int, required=True, help="M >= 0 linear obstacles")
    w.add_argument("--episodes", type=int, default=1, help="B episodes in one batch (default 1)")
    w.add_argument("--duration", type=float, default=10.0, help="simulated seconds (default 10)")
    w.add_argument("--seed", type=int, default=0)
    w.add_argument("--law", help="avoidance law (default paper)")
    w.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a field of the generated scenario")
    w.add_argument("--out", help="output folder (default results/lattice-swarm-NxM)")
    w.set_defaults(func=_cmd_swarm)
    from reformation.cli.compare import add_compare_parser

    add_compare_parser(sub)
    a = sub.add_parser("audit", help="Theorem 1 audit: how often each law increases d_m, with counterexamples")
    a.add_argument("--laws", default="paper,corrected,paper:cross_sign=textbook",
                   help="comma-separated laws, NAME or NAME:param=value (default: %(default)s)")
    a.add_argument("--samples", type=int, default=20000)
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--counterexamples", type=int, default=2, help="printed per law")
    a.add_argument("--json", action="store_true")
    a.add_argument("--closed-loop", type=int, metavar="N", default=0,
                   help="also run N closed-loop single-agent encounters per law (share closer than the collision radius)")
    a.set_defaults(func=_cmd_audit)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        _load_plugins(args.plugin)
        return args.func(args)
    except InputError as exc:
        print(f"reformation: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
