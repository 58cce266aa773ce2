"""``reformation audit [--laws SPECS] [--samples N] [--closed-loop N] [--json]``: Theorem 1, checked."""

from __future__ import annotations

import json

from reformation.cli.common import integer, law_help, law_list, plural

__all__ = ["add_audit_parser"]

DEFAULT_LAWS = "paper,corrected,paper:cross_sign=textbook"

# closed-loop table: (header, key, format)
_LOOP_COLUMNS = (
    ("collided", "collided", "{}"),
    ("share", "share_collided", "{:.2%}"),
    ("nominal collided", "nominal_collided", "{}"),
    ("mean min clearance [m]", "mean_min_clearance", "{:.3f}"),
    ("min min clearance [m]", "min_min_clearance", "{:.3f}"),
)


def table(header: list[str], rows: list[list[str]], *, indent: str = "  ") -> str:
    """A plain text table: the first column left-aligned, the others right-aligned."""
    widths = [max(len(str(r[k])) for r in [header, *rows]) for k in range(len(header))]

    def line(cells):
        return indent + "  ".join(f"{c:<{w}}" if k == 0 else f"{c:>{w}}" for k, (c, w) in enumerate(zip(cells, widths)))

    return "\n".join([line(header), *(line(r) for r in rows)])


def _cmd_audit(args) -> int:
    from reformation.studies.audit import approach_audit

    laws = law_list(args.laws, "--laws")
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
          f"in which the push increases d_m ({plural(args.samples, 'sample')}, seed {args.seed}, dt 1e-3)")
    width = max(len(r["law"]) for r in rows)
    for r, res in zip(rows, results):
        unchanged = res.unchanged / res.samples
        print(f"  {r['law']:<{width}}  {r['share_increased']:7.2%} increase  {r['share_decreased']:7.2%} decrease"
              f"  {unchanged:7.2%} unchanged")
    for law, res in zip(laws, results):
        for cx in res.counterexamples[: args.counterexamples]:
            P, V, u, before, after = cx
            print(f"  counterexample ({law}): P = {tuple(round(float(x), 3) for x in P)}, "
                  f"V = {tuple(round(float(x), 3) for x in V)}, push = {tuple(round(float(x), 3) for x in u)}: "
                  f"d_m {before:.4f} -> {after:.4f}")
    if loop_rows:
        first = loop_rows[0]
        print(f"Closed-loop encounters ({args.closed_loop} per law, seed {first['seed']}, dt {first['dt']:g} s, "
              f"sensing {first['sensing']}): share closer than the collision radius ({first['collision_radius']:g} m)")
        print(table(["law", *(h for h, _, _ in _LOOP_COLUMNS)],
                    [[r["law"], *(fmt.format(r[key]) for _, key, fmt in _LOOP_COLUMNS)] for r in loop_rows]))
    return 0


def add_audit_parser(subparsers):
    """Register ``reformation audit``; returns its parser."""
    a = subparsers.add_parser("audit", help="Theorem 1 audit: how often each law increases d_m, with counterexamples")
    a.add_argument("--laws", default=DEFAULT_LAWS,
                   help=law_help(f"comma-separated laws (default: {DEFAULT_LAWS})").replace("%", "%%"))
    a.add_argument("--samples", type=integer(1), default=20000, metavar="N",
                   help="approach configurations sampled per law (default: %(default)s)")
    a.add_argument("--seed", type=integer(0), default=0,
                   help="seed of the sampling and of the closed-loop geometry (default: %(default)s)")
    a.add_argument("--counterexamples", type=integer(0), default=2, metavar="K",
                   help="counterexamples printed per law (default: %(default)s)")
    a.add_argument("--json", action="store_true", help="print the results as JSON")
    a.add_argument("--closed-loop", type=integer(0), metavar="N", default=0,
                   help="also run N closed-loop single-agent encounters per law (share closer than the collision radius)")
    a.set_defaults(func=_cmd_audit)
    return a
