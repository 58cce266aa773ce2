"""``reformation run SCENARIO... [--out DIR] [--set KEY=VALUE]... [--law SPEC] [--no-figures]``."""

from __future__ import annotations

import sys
from pathlib import Path

from reformation.cli.common import assignments, law_help, law_spec, output_folder, summary
from reformation.config.validation import InputError

__all__ = ["add_run_parser"]


def _cmd_run(args) -> int:
    from reformation.config.scenario import load_scenario
    from reformation.outputs.save import save_run
    from reformation.sim import simulate
    from reformation.topology.checks import check_formation

    overrides = {}
    law = None
    if args.law is not None:
        law, params = law_spec(args.law, "--law")
        overrides = {f"avoidance.{k}": v for k, v in params.items()}
    overrides.update(assignments(args.set))                   # --set after --law: it wins
    for src in args.scenario:
        if not src.strip():
            raise InputError(f"SCENARIO must be a built-in name or a .toml path; got {src!r}")
    scenarios = [load_scenario(src, overrides, law=law) for src in args.scenario]   # validate all first
    for s in scenarios:                  # and their graphs (leader reaches all, step bound), before any run
        check_formation(s)
    if args.out is not None and not args.out:
        raise InputError("--out must name a folder; got ''")
    one = args.out is not None and len(scenarios) == 1
    base = Path(args.out) if args.out is not None else Path("results")
    targets = [base if one else base / s.name for s in scenarios]
    seen = {}
    for s, t in zip(scenarios, targets):
        if t in seen:
            raise InputError(f"SCENARIO names must differ: {seen[t]!r} and {s.name!r} would write to the same "
                             f"folder {str(t)!r}")
        seen[t] = s.name
    if not one:
        from reformation.outputs.save import check_folder_path

        check_folder_path(base, "--out")
    folders = [output_folder(t) for t in targets]             # every path checked before anything runs
    try:
        for f in folders:
            f.open()
        for s, f in zip(scenarios, folders):
            result = simulate(s, progress=sys.stderr.isatty(), record=True)
            metrics = save_run(result, f.stage, extra_metrics=result.analysis)
            if not args.no_figures:
                from reformation.outputs import save_figures

                save_figures(result.trajectory, metrics, f.stage, title=s.name,
                             protection_radius=result.model.law.protection_radius,
                             collision_radius=min((o.collision_radius for o in s.obstacles), default=None),
                             predicted_resilience=result.analysis["predicted_resilience"])
            f.commit()
            print(summary(s.name, metrics))
            print(f"  -> {f.path}/")
    finally:
        for f in reversed(folders):
            f.discard()                    # the unfinished ones (a finished folder is not touched)
    return 0


def add_run_parser(subparsers):
    """Register ``reformation run``; returns its parser."""
    r = subparsers.add_parser("run", help="simulate scenarios; write metrics, trajectory, resolved scenario and figures")
    r.add_argument("scenario", nargs="+", help="built-in name (see `reformation scenarios`) or TOML path")
    r.add_argument("--out", metavar="DIR", help="output folder (default results/NAME; with one scenario, DIR itself). It must be "
                                 "new, empty, or a folder reformation wrote (its files are then replaced); the "
                                 "folder appears when the run is finished, and an interrupted run leaves none")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a field, e.g. topology.comm_range=2.5 (TOML value); repeatable")
    r.add_argument("--law", metavar="SPEC",
                   help=law_help("avoidance law (keeps the parameters it shares with the scenario's law)"))
    r.add_argument("--no-figures", action="store_true", help="skip the figures")
    r.set_defaults(func=_cmd_run)
    return r
