"""``reformation compare``: the argparse side of :mod:`reformation.studies.compare`."""

from __future__ import annotations

from reformation.config.validation import InputError
from reformation.cli.common import assignments, integer, law_help, law_list, output_folder, plural
from reformation.studies.compare import comparison_figures, compare, default_laws, markdown_table, write_table

__all__ = ["add_compare_parser"]


def _cmd_compare(args) -> int:
    import sys

    from reformation.studies.suites import suite_or_scenario

    laws = law_list(args.laws, "--laws") if args.laws is not None else default_laws()
    overrides = assignments(args.set)
    if args.scheduler is not None and args.jobs != 1:
        raise InputError(f"--jobs must be left out with --scheduler (its cluster has its own workers); "
                         f"got --jobs {args.jobs}")
    suite = suite_or_scenario(args.suite, seeds=args.seeds, seed=args.seed)   # unknown: one line, exit 2
    folder = output_folder(args.out) if args.out is not None else None   # checked before anything runs
    if folder is not None:
        folder.open()
    try:
        rows = compare(suite, laws, overrides=overrides, own_defaults=args.own_defaults, jobs=args.jobs,
                       scheduler=args.scheduler, progress=sys.stderr.isatty())
        if folder is not None:
            write_table(rows, folder.stage)
            if not args.no_figures:
                comparison_figures(rows, folder.stage)
            folder.commit()
    finally:
        if folder is not None:
            folder.discard()                                               # unless committed
    print(f"# compare {args.suite}: {plural(len(laws), 'law')}, {plural(args.seeds, 'seed')} (base seed {args.seed})\n")
    print(markdown_table(rows), end="")
    if folder is not None:
        print(f"\n-> {folder.path}/")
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
    c.add_argument("suite", help=f"suite of scenarios ({', '.join(suite_names())}), or one scenario: a built-in "
                                 "name or a .toml path (its replicates differ in simulation.seed only)")
    c.add_argument("--laws", default=None,
                   help=law_help("comma-separated laws (default: paper,corrected and whichever of apf,orca,cbf,none "
                                 "are registered)"))
    c.add_argument("--seeds", type=integer(1), default=3, metavar="N",
                   help="replicates per scenario (default: %(default)s)")
    c.add_argument("--seed", type=integer(0), default=0, help="base seed of the suite (default: %(default)s)")
    c.add_argument("--out", metavar="DIR", help="write comparison.md, comparison.csv and bar charts to this folder (new, empty or "
                                 "one reformation wrote; it appears when the comparison is finished)")
    c.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a field of every scenario, e.g. simulation.duration=60 (TOML value)")
    c.add_argument("--own-defaults", action="store_true",
                   help="give each law its own defaults, not the parameters it shares by name with the scenario's law")
    c.add_argument("--jobs", type=integer(1), default=1, metavar="J",
                   help="worker processes of a local Dask cluster (default: %(default)s, in this process)")
    c.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a running Dask cluster: tcp://HOST:PORT or a scheduler file (.json)")
    c.add_argument("--no-figures", action="store_true", help="with --out: skip the bar charts")
    c.set_defaults(func=_cmd_compare)
    return c
