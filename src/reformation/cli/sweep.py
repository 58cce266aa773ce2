"""``reformation sweep STUDY.toml --out DIR`` and ``reformation summarize DIR``."""

from __future__ import annotations

import sys

from reformation.cli.common import integer, plural
from reformation.config.validation import InputError

__all__ = ["add_sweep_parser", "add_summarize_parser", "add_studies_parser"]


def _formats(text: str) -> tuple[str, ...]:
    allowed = ("png", "pdf", "svg")
    items = tuple(x.strip().lower() for x in text.split(","))
    bad = [x for x in items if x not in allowed]
    if bad or not items:
        raise InputError(f"--format must be a comma-separated list of {', '.join(allowed)}; got {text!r}")
    return tuple(dict.fromkeys(items))


def _cmd_sweep(args) -> int:
    from reformation.studies.study import load_study
    from reformation.studies.sweep import sweep

    if args.workers is not None and args.scheduler is not None:
        raise InputError(f"--workers must be left out with --scheduler (its cluster has its own workers); "
                         f"got --workers {args.workers}")
    study = load_study(args.study)                      # every cell validated before anything runs
    where = (f"the cluster at {args.scheduler}" if args.scheduler else "this process" if args.workers == 0 else
             f"a local cluster of {plural(args.workers, 'worker')}" if args.workers else "a local cluster")
    print(f"# sweep {args.study}: {plural(len(study), 'cell')} x {plural(study.episodes, 'episode')} "
          f"({', '.join(study.laws)}) on {where}", flush=True)
    report = sweep(study, args.out, workers=args.workers, scheduler=args.scheduler, force=args.force,
                   progress=sys.stderr.isatty() and not args.no_progress)
    rate = report.rows / report.seconds if report.seconds > 0 else 0.0
    skipped = f"; {plural(report.skipped, 'cell')} already there" if report.skipped else ""
    print(f"{plural(report.ran, 'cell')} run, {plural(report.rows, 'row')} written in {report.seconds:.1f} s "
          f"({rate:,.0f} rows/s){skipped}")
    print(f"  -> {report.path}/results.parquet  (reformation summarize {report.path})")
    return 0


def _cmd_summarize(args) -> int:
    from reformation.studies.summary import summarize

    formats = _formats(args.format)
    rows, md, files = summarize(args.dir, figures=not args.no_figures, formats=formats)
    print(f"# summarize {args.dir}: {plural(len(rows), 'cell')}\n")
    print(md, end="")
    print(f"\n-> {', '.join(str(f) for f in files[:2])}" + (f" and {plural(len(files) - 2, 'figure')}"
                                                          if len(files) > 2 else ""))
    return 0


def add_sweep_parser(subparsers):
    """Register ``reformation sweep``; returns its parser."""
    s = subparsers.add_parser("sweep", help="run a study (grid or random design x laws x episodes) on Dask into a "
                                            "Parquet dataset; resumable")
    s.add_argument("study", metavar="STUDY", help="study file (.toml; docs/studies.md) or a built-in study's name "
                                                  "(reformation studies lists them)")
    s.add_argument("--out", required=True, metavar="DIR",
                   help="the study's folder: study.toml, scenario.toml and results.parquet/ (new, empty, or one "
                        "this study wrote: then only the cells not yet there run)")
    s.add_argument("--workers", type=integer(0), default=None, metavar="N",
                   help="worker processes of a local Dask cluster (default: the CPUs; 0: in this process)")
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="join a running Dask cluster: tcp://HOST:PORT or a scheduler file (.json)")
    s.add_argument("--force", action="store_true", help="start over when DIR holds a different study")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.set_defaults(func=_cmd_sweep)
    return s


def _cmd_studies(args) -> int:
    from reformation.studies.study import builtin_studies, load_study

    names = builtin_studies()
    width = max(map(len, names), default=0)
    for name, description in names.items():
        if args.verbose:
            study = load_study(name)
            description += f" ({plural(len(study), 'cell')} x {plural(study.episodes, 'episode')})"
        print(f"{name:<{width}}  {description}")
    return 0


def add_studies_parser(subparsers):
    """Register ``reformation studies``; returns its parser."""
    s = subparsers.add_parser("studies", help="list the built-in studies (reformation sweep NAME --out DIR runs one)")
    s.add_argument("-v", "--verbose", action="store_true", help="with each study's cells and episodes")
    s.set_defaults(func=_cmd_studies)
    return s


def add_summarize_parser(subparsers):
    """Register ``reformation summarize``; returns its parser."""
    s = subparsers.add_parser("summarize", help="per-cell aggregates of a sweep (rates with 95%% Wilson intervals, "
                                                "mean ± std) and plots")
    s.add_argument("dir", metavar="DIR", help="a folder written by reformation sweep")
    s.add_argument("--no-figures", action="store_true", help="tables only")
    s.add_argument("--format", default="png", metavar="LIST", help="figure formats: png, pdf, svg (default: png)")
    s.set_defaults(func=_cmd_summarize)
    return s
