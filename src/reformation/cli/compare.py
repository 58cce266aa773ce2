"""``reformation compare``: the argparse side of :mod:`reformation.studies.compare`."""

from __future__ import annotations

from reformation.config.scenario import parse_assignments
from reformation.studies.compare import check_laws, comparison_figures, compare, default_laws, markdown_table, write_table

__all__ = ["add_compare_parser"]


def _cmd_compare(args) -> int:
    import sys

    from reformation.studies.suites import make_suite

    laws = check_laws([x.strip() for x in args.laws.split(",") if x.strip()]) if args.laws else default_laws()
    overrides = parse_assignments(args.set or [])
    suite = make_suite(args.suite, seeds=args.seeds, seed=args.seed)      # unknown suite: one line, exit 2
    rows = compare(suite, laws, overrides=overrides, own_defaults=args.own_defaults, jobs=args.jobs,
                   progress=sys.stderr.isatty())
    print(f"# compare {args.suite}: {len(laws)} laws, {args.seeds} seeds (base seed {args.seed})\n")
    print(markdown_table(rows), end="")
    if args.out:
        write_table(rows, args.out)
        if not args.no_figures:
            comparison_figures(rows, args.out)
        print(f"\n-> {args.out}/")
    return 0


def add_compare_parser(subparsers):
    """Register ``reformation compare SUITE [--laws ...] [--seeds N] [--seed S] [--out DIR]``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        From ``ArgumentParser.add_subparsers``.

    Returns
    -------
    argparse.ArgumentParser
        The ``compare`` parser (its handler set as ``func``).
    """
    from reformation.studies.suites import suite_names

    c = subparsers.add_parser("compare", help="run several avoidance laws on a suite of scenarios; table of mean ± std")
    c.add_argument("suite", help=f"suite of scenarios: {', '.join(suite_names())}")
    c.add_argument("--laws", default=None,
                   help="comma-separated laws, NAME or NAME:param=value (default: paper,corrected and whichever "
                        "of apf,orca,cbf,none are registered)")
    c.add_argument("--seeds", type=int, default=3, help="replicates per scenario (default: %(default)s)")
    c.add_argument("--seed", type=int, default=0, help="base seed of the suite (default: %(default)s)")
    c.add_argument("--out", help="write comparison.md, comparison.csv and bar charts to this folder")
    c.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a field of every scenario, e.g. simulation.duration=60 (TOML value)")
    c.add_argument("--own-defaults", action="store_true",
                   help="give each law its own defaults, not the parameters it shares by name with the scenario's law")
    c.add_argument("--jobs", type=int, default=1, help="worker processes (default: %(default)s)")
    c.add_argument("--no-figures", action="store_true", help="with --out: skip the bar charts")
    c.set_defaults(func=_cmd_compare)
    return c
