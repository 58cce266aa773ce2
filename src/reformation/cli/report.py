"""``reformation report DIR [DIR ...] [--out FILE]``: the argparse side of :mod:`reformation.outputs.report`."""

from __future__ import annotations

__all__ = ["add_report_parser"]


def _cmd_report(args) -> int:
    from reformation.outputs.report import write_report

    path = write_report(args.dirs, args.out)
    print(f"-> {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0


def add_report_parser(subparsers):
    """Register ``reformation report DIR [DIR ...] [--out FILE]``; returns its parser."""
    r = subparsers.add_parser("report", help="write report.html: one self-contained page (player, link timeline, "
                                             "metrics, figures, scenario; a comparison's sortable table and charts)")
    r.add_argument("dirs", nargs="+", metavar="DIR",
                   help="a folder written by reformation run (with trajectory.npz) or reformation compare "
                        "(with comparison.csv); one section each")
    r.add_argument("--out", metavar="FILE",
                   help="where to write (default DIR/report.html with one DIR, ./report.html with several); "
                        "written under a temporary name and renamed")
    r.set_defaults(func=_cmd_report)
    return r
