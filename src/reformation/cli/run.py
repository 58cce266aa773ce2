"""``reformation run SCENARIO... [--out DIR] [--set KEY=VALUE]... [--law SPEC] [--no-figures]``."""

from __future__ import annotations

import sys
from pathlib import Path

from reformation.cli.common import assignments, integer, law_help, law_spec, output_folder, summary
from reformation.config.validation import InputError

__all__ = ["add_run_parser", "add_animate_parser", "add_animation_options"]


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
    if args.animate is not None and args.episodes is not None:
        raise InputError(f"--animate needs a recorded run; got --episodes {args.episodes} (a Monte Carlo keeps no "
                         "trajectory)")
    one = args.out is not None and len(scenarios) == 1
    base = Path(args.out) if args.out is not None else Path("results")
    targets = [base if one else base / s.name for s in scenarios]
    seen = {}
    randomization = _randomization(args)
    formats = _figure_formats(args.format)
    snapshots = _snapshot_times(args.snapshots)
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
            if args.episodes is not None:
                print(_monte_carlo(s, args.episodes, randomization, f.stage))
                f.commit()
                print(f"  -> {f.path}/")
                continue
            result = simulate(s, progress=sys.stderr.isatty(), record=True)
            metrics = save_run(result, f.stage, extra_metrics=result.analysis)
            if not args.no_figures:
                from reformation.outputs import save_figures

                save_figures(result.trajectory, metrics, f.stage, title=s.name,
                             protection_radius=result.model.law.protection_radius,
                             collision_radius=min((o.collision_radius for o in s.obstacles), default=None),
                             predicted_resilience=result.analysis["predicted_resilience"],
                             formats=formats, snapshots=snapshots)
            if args.animate is not None:
                from reformation.outputs.animation import animate

                animate(result.trajectory, f.stage / f"animation.{args.animate}", fps=args.fps, speed=args.speed,
                        protection_radius=result.model.law.protection_radius, title=s.name,
                        progress=sys.stderr.isatty())
            f.commit()
            print(summary(s.name, metrics))
            print(f"  -> {f.path}/")
    finally:
        for f in reversed(folders):
            f.discard()                    # the unfinished ones (a finished folder is not touched)
    return 0


def add_animation_options(p, flag: str) -> None:
    """``--animate [mp4|gif]`` (or ``--format``), ``--fps``, ``--speed`` on parser ``p``."""
    from reformation.cli.common import real

    if flag == "--animate":
        p.add_argument("--animate", nargs="?", const="mp4", choices=("mp4", "gif"), default=None,
                       help="also write animation.mp4 (H.264), or animation.gif with --animate gif")
    else:
        p.add_argument("--format", choices=("mp4", "gif"), default="mp4", help="mp4 (H.264, default) or gif")
    p.add_argument("--fps", type=integer(1), default=30, help="frames per second of the animation (default: 30)")
    p.add_argument("--speed", type=real(0.0, strict=True), default=None, metavar="X",
                   help="run seconds per video second (default: a 10 to 20 s video whatever the run length)")


def _figure_formats(text: str) -> tuple[str, ...]:
    from reformation.outputs.figures import FIGURE_FORMATS

    items = tuple(dict.fromkeys(x.strip().lower() for x in text.split(",")))
    bad = [x for x in items if x not in FIGURE_FORMATS]
    if bad or not items:
        raise InputError(f"--format must be a comma-separated list of {', '.join(FIGURE_FORMATS)}; got {text!r}")
    return items


def _snapshot_times(text):
    if text is None:
        return None
    try:
        times = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise InputError(f"--snapshots must be comma-separated times in s, e.g. 30,60,150; got {text!r}") from None
    if not times:
        raise InputError(f"--snapshots must name at least one time in s, e.g. 30,60,150; got {text!r}")
    return times


def _randomization(args):
    """``--randomize`` as a Randomization (``None`` without ``--episodes``)."""
    from reformation.config.validation import build
    from reformation.studies.episodes import Randomization

    if args.episodes is None:
        if args.randomize is not None:
            raise InputError(f"--randomize needs --episodes (a Monte Carlo of that many episodes); got --randomize "
                             f"{args.randomize!r} alone")
        return None
    table = {}
    for item in (args.randomize or "").split(","):
        if not item.strip():
            continue
        key, sep, value = item.partition("=")
        try:
            table[key.strip()] = float(value) if sep else None
        except ValueError:
            raise InputError(f"--randomize {key.strip()} must be a number; got {value!r}") from None
        if not sep:
            raise InputError(f"--randomize must be KEY=VALUE items, e.g. position_std=0.2,obstacle_velocity_std=0.02; "
                             f"got {item!r}")
    return build(Randomization, table, "--randomize")


def _monte_carlo(scenario, episodes: int, randomization, folder) -> str:
    """Run ``episodes`` of ``scenario`` as one batch, write episodes.parquet, metrics.json
    (the aggregate) and scenario.toml into ``folder``; return the block to print."""
    import dataclasses
    import io
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    from reformation.core.files import atomic_write_bytes
    from reformation.outputs.save import scenario_toml
    from reformation.sim.simulate import engine_of
    from reformation.studies.study import metric_arrays, run_cell
    from reformation.studies.summary import SUMMARY_METRICS, aggregate_columns

    seed = scenario.simulation.seed
    cols = run_cell((scenario, episodes, seed, randomization))
    table = pa.table({"episode": pa.array(range(episodes), pa.int64()), **metric_arrays(cols)})
    buf = io.BytesIO()
    pq.write_table(table, buf)
    agg = aggregate_columns(cols)
    rnd = dataclasses.asdict(randomization)
    engine, note = engine_of(scenario, episodes)
    metrics = {"scenario": scenario.name, "law": scenario.avoidance.law, "seed": seed, "randomization": rnd,
               "engine": engine, "engine_note": note, **agg}
    atomic_write_bytes(folder / "episodes.parquet", buf.getvalue())
    atomic_write_bytes(folder / "scenario.toml", scenario_toml(scenario).encode())
    atomic_write_bytes(folder / "metrics.json", (json.dumps(metrics, indent=2) + "\n").encode())

    def rate(name):
        return f"{agg[name]:.3f} [{agg[name + '_low']:.3f}, {agg[name + '_high']:.3f}]"

    def mean(name):
        m, sd, n = agg[f"{name}_mean"], agg[f"{name}_std"], agg[f"{name}_n"]
        if m is None:
            return "- (no episode has a value)"
        text = f"{m:.3f}" + (f" ± {sd:.3f}" if sd is not None else "")
        return text + (f" (n={n})" if n != episodes else "")

    rows = [("law", scenario.avoidance.law),
            ("engine", engine + (f" (not compiled: {note})" if note else "")),
            ("randomization", ", ".join(f"{k}={v:g}" for k, v in rnd.items() if v) or "none"),
            ("collision rate [95% CI]", rate("collision_rate")),
            ("restored rate [95% CI]", rate("restored_rate"))]
    rows += [(f"{m} [{u}]" if u else m, mean(m)) for m, u in SUMMARY_METRICS]
    width = max(len(k) for k, _ in rows)
    head = f"== {scenario.name}: {episodes:,} episode{'s' if episodes != 1 else ''} (seed {seed}) =="
    return "\n".join([head] + [f"  {k:<{width}}  {v}" for k, v in rows])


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
    r.add_argument("--format", default="png", metavar="LIST",
                   help="figure formats, comma-separated: png, pdf, svg (default: png)")
    r.add_argument("--snapshots", metavar="TIMES",
                   help="times of the snapshot panels in s, e.g. 30,60,150 (default: before, during and after the "
                        "encounter)")
    add_animation_options(r, "--animate")
    r.add_argument("--episodes", type=integer(1), metavar="B",
                   help="a Monte Carlo: B randomised episodes in one batch; writes episodes.parquet (one row per "
                        "episode) and the aggregate in metrics.json, no trajectory or figures")
    r.add_argument("--randomize", metavar="KEY=VALUE,...",
                   help="with --episodes: the perturbations, e.g. position_std=0.2,obstacle_velocity_std=0.02 "
                        "(fields of reformation.Randomization: position_std, obstacle_position_std, "
                        "obstacle_velocity_std)")
    r.set_defaults(func=_cmd_run)
    return r


def _cmd_animate(args) -> int:
    """``reformation animate RUN_DIR``: the animation of a run folder's trajectory.npz."""
    from reformation.config.scenario import load_scenario
    from reformation.outputs.animation import animate
    from reformation.sim.trajectory import Trajectory

    folder = Path(args.run_dir)
    traj_path = folder / "trajectory.npz"
    if not folder.is_dir() or not traj_path.is_file():
        raise InputError(f"RUN_DIR must be a folder written by reformation run (with trajectory.npz); got "
                         f"{str(folder)!r}{'' if folder.is_dir() else ', which is not a folder'}")
    traj = Trajectory.load(traj_path)
    radius, title = None, folder.name
    if (folder / "scenario.toml").is_file():
        s = load_scenario(folder / "scenario.toml")
        radius, title = s.avoidance.build().protection_radius, s.name
    out = Path(args.out) if args.out else folder / f"animation.{args.format}"
    path = animate(traj, out, fmt=args.format, fps=args.fps, speed=args.speed, protection_radius=radius, title=title,
                   progress=sys.stderr.isatty())
    print(f"-> {path}")
    return 0


def add_animate_parser(subparsers):
    """Register ``reformation animate RUN_DIR``; returns its parser."""
    a = subparsers.add_parser("animate", help="write animation.mp4 (or .gif) of a run folder")
    a.add_argument("run_dir", metavar="RUN_DIR", help="a folder written by reformation run")
    add_animation_options(a, "--format")
    a.add_argument("--out", metavar="FILE", help="where to write (default RUN_DIR/animation.FORMAT)")
    a.set_defaults(func=_cmd_animate)
    return a
