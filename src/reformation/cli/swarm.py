"""``reformation swarm --agents N --obstacles M [--episodes B] ...``: a lattice swarm, B episodes.

The episodes are randomised (:class:`reformation.studies.episodes.Randomization`): by
default each obstacle's start moves by a Gaussian of ``OBSTACLE_POSITION_STD`` = 0.2 m
(the spread of ``benchmarks/bench_episodes.py``), so no two episodes are the same; with
every ``--*-std`` at 0 they are identical, and the output says so.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from reformation.cli.common import assignments, integer, law_help, law_spec, output_folder, plural, real, summary

__all__ = ["add_swarm_parser", "OBSTACLE_POSITION_STD", "EPISODE_BLOCKS_MAX"]

#: Default spread of each obstacle's start between episodes, m.
OBSTACLE_POSITION_STD = 0.2
#: Up to this many episodes, one summary block each; above, the aggregate only.
EPISODE_BLOCKS_MAX = 5
TOLERATED = "not computed; `reformation topology {out}/scenario.toml` gives it"

# (label, keys): the aggregate's rows; two keys share a row as "a / b"
_AGGREGATE = (
    ("min clearance [m]", ("min_clearance",)),
    ("collisions (obstacle / agent)", ("collisions", "agent_collisions")),
    ("min agent separation [m]", ("min_agent_separation",)),
    ("links broken / recovered", ("links_broken", "links_recovered")),
    ("max arcs down at once", ("max_simultaneous_outage",)),
    ("links down at end", ("links_down_at_end",)),
    ("extra links", ("extra_links",)),
    ("min wall clearance [m]", ("min_wall_clearance",)),
    ("wall collisions", ("wall_collisions",)),
    ("deadlocked agents", ("deadlocked_agents",)),
    ("final formation error [m]", ("final_formation_error",)),
    ("recovery time [s]", ("recovery_time",)),
)


def _stats(values) -> dict | None:
    """Mean, std (population, as ``compare``), min, max and count of the values that are not None."""
    v = np.asarray([x for x in values if x is not None], float)
    if v.size == 0:
        return None
    return {"mean": float(v.mean()), "std": float(v.std()), "min": float(v.min()), "max": float(v.max()),
            "n": int(v.size)}


def aggregate(episode_metrics: list[dict]) -> dict:
    """Per metric of the summary, :func:`_stats` over episodes; ``formation_restored``: the count."""
    keys = [k for _, ks in _AGGREGATE for k in ks]
    out = {k: _stats([m.get(k) for m in episode_metrics]) for k in keys}
    out["formation_restored"] = {"n": int(sum(bool(m["formation_restored"]) for m in episode_metrics)),
                                 "of": len(episode_metrics)}
    return out


def aggregate_text(name: str, agg: dict, episodes: int) -> str:
    def one(key):
        st = agg[key]
        if st is None:
            return "-"
        text = f"{st['mean']:.3g} ± {st['std']:.2g}"
        return text + (f" ({st['n']} of {episodes})" if st["n"] < episodes else "")

    rows = [(label, " / ".join(one(k) for k in keys)) for label, keys in _AGGREGATE]
    rows.insert(-1, ("formation restored", f"{agg['formation_restored']['n']} of {episodes}"))
    ranges = {label: agg[keys[0]] for label, keys in _AGGREGATE if len(keys) == 1}
    width = max(len(k) for k, _ in rows)
    vwidth = max(len(v) for _, v in rows)
    lines = [f"== {name}: mean ± std over {episodes} episodes (min .. max) =="]
    for label, value in rows:
        st = ranges.get(label)
        span = f"  ({st['min']:.3g} .. {st['max']:.3g})" if st else ""
        lines.append(f"  {label:<{width}}  {value:<{vwidth}}{span}".rstrip())
    return "\n".join(lines)


def _cmd_swarm(args) -> int:
    from reformation.studies.episodes import Randomization, simulate_episodes
    from reformation.config.scenario import with_overrides
    from reformation.core.files import atomic_write_bytes
    from reformation.outputs.save import scenario_toml
    from reformation.studies.swarm import lattice_swarm

    law, params = law_spec(args.law or "paper", "--law")
    s = lattice_swarm(args.agents, args.obstacles, seed=args.seed, duration=args.duration, law=law,
                      extra={"avoidance": params} if params else None)
    if args.set:
        s = with_overrides(s, assignments(args.set))
    rand = Randomization(position_std=args.position_std, obstacle_position_std=args.obstacle_position_std,
                         obstacle_velocity_std=args.obstacle_velocity_std)
    folder = output_folder(args.out if args.out is not None else Path("results") / s.name)   # before computing
    with folder as stage:
        t0 = time.perf_counter()
        figures = not args.no_figures and args.episodes <= FIGURE_EPISODES_MAX
        result = simulate_episodes(s, args.episodes, randomization=rand, progress=sys.stderr.isatty(), record=figures)
        elapsed = time.perf_counter() - t0
        steps = s.simulation.steps + 1
        agg = aggregate(result.episode_metrics)
        summary_ = {"scenario": s.name, "law": s.avoidance.law, "agents": s.agents.count,
                    "obstacles": len(s.obstacles), "episodes": args.episodes,
                    "randomization": {"position_std": rand.position_std,
                                      "obstacle_position_std": rand.obstacle_position_std,
                                      "obstacle_velocity_std": rand.obstacle_velocity_std},
                    "wall_time_s": elapsed, "ms_per_step": 1e3 * elapsed / steps,
                    "aggregate": agg, "episode_metrics": result.episode_metrics}
        atomic_write_bytes(stage / "scenario.toml", scenario_toml(s).encode())
        atomic_write_bytes(stage / "metrics.json", (json.dumps(summary_, indent=1) + "\n").encode())
        if figures:                                   # episode 0's figures (a swarm's snapshots: density, links near obstacles)
            from reformation.outputs import save_figures

            save_figures(result.trajectory, result.episode_metrics[0], stage, title=f"{s.name}, episode 0",
                         protection_radius=result.model.law.protection_radius,
                         collision_radius=min((o.collision_radius for o in s.obstacles), default=None),
                         predicted_resilience=result.analysis.get("predicted_resilience"))
    tolerated = TOLERATED.format(out=folder.path)
    if args.episodes <= EPISODE_BLOCKS_MAX:
        for b, m in enumerate(result.episode_metrics):
            print(summary(f"{s.name} episode {b}", {"law": s.avoidance.law, **m}, tolerated=tolerated))
    if args.episodes > 1:
        print(aggregate_text(s.name, agg, args.episodes))
        if rand.position_std == rand.obstacle_position_std == rand.obstacle_velocity_std == 0:
            print(f"  note: the {args.episodes} episodes are identical (no randomization: every --*-std is 0)")
    print(f"  {plural(steps, 'step')} of {args.episodes} x {plural(s.agents.count, 'agent')} in {elapsed:.1f} s "
          f"({1e3 * elapsed / steps:.1f} ms per step, set-up and metrics included)")
    if not args.no_figures and not figures:
        print(f"  note: no figures for more than {FIGURE_EPISODES_MAX} episodes (the trajectories would be kept in "
              "memory); run one episode for them")
    print(f"  -> {folder.path}/")
    return 0


#: Episodes above which ``swarm`` records no trajectory and writes no figures.
FIGURE_EPISODES_MAX = 4


def add_swarm_parser(subparsers):
    """Register ``reformation swarm``; returns its parser."""
    w = subparsers.add_parser("swarm", help="a large swarm: N agents on a lattice (about 3 links each) crossed by "
                                            "M obstacles, B randomised episodes in one batch")
    w.add_argument("--agents", type=integer(2), required=True, metavar="N", help="N >= 2 agents")
    w.add_argument("--obstacles", type=integer(0), required=True, metavar="M", help="M >= 0 linear obstacles")
    w.add_argument("--episodes", type=integer(1), default=1, metavar="B",
                   help=f"B episodes in one batch (default 1); one summary each up to {EPISODE_BLOCKS_MAX}, "
                        "then mean ± std over them")
    w.add_argument("--duration", type=real(0, strict=True, unit="s"), default=10.0,
                   help="simulated seconds (default 10)")
    w.add_argument("--seed", type=integer(0), default=0,
                   help="seed of the obstacles' draw and of the episodes' streams (default 0)")
    w.add_argument("--position-std", type=real(0, strict=False, unit="m"), default=0.0,
                   help="per episode, each agent's start moves by a Gaussian of this std, m (default 0)")
    w.add_argument("--obstacle-position-std", type=real(0, strict=False, unit="m"), default=OBSTACLE_POSITION_STD,
                   help="per episode, each obstacle's start moves by a Gaussian of this std, m (default "
                        f"{OBSTACLE_POSITION_STD}: no two episodes alike; 0 with the other two at 0: identical episodes)")
    w.add_argument("--obstacle-velocity-std", type=real(0, strict=False, unit="m/s"), default=0.0,
                   help="per episode, each obstacle's velocity changes by a Gaussian of this std, m/s (default 0)")
    w.add_argument("--law", metavar="SPEC", help=law_help("avoidance law (default paper)"))
    w.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a field of the generated scenario")
    w.add_argument("--out", metavar="DIR", help="output folder (default results/lattice-swarm-NxM); new, empty or one "
                                 "reformation wrote, it appears when the batch is finished")
    w.add_argument("--no-figures", action="store_true", help="skip the figures (of episode 0)")
    w.set_defaults(func=_cmd_swarm)
    return w
