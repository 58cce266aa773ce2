"""The three paper scenarios under each robot dynamics: clearance, link breaks, restoration.

Runs ``paper-linear``, ``paper-circular`` and ``paper-broken`` (one episode each, the
scenario's own seed and duration) with the single integrator, the unicycle with loose limits
(the defaults: ``l = 0.05 m``, no speed or turn-rate limit), the unicycle with
``agents.preset = "gritsbot"`` (0.2 m/s, 3.636 rad/s, ``l = 0.05 m``), the double integrator
(defaults: ``k = 5 /s``, no limits) and the double integrator with
``agents.max_acceleration = 0.5``, under the ``paper`` and the ``corrected`` law, and prints
one markdown table (the one in ``docs/dynamics.md``)::

    python benchmarks/dynamics_table.py              # both laws
    python benchmarks/dynamics_table.py --law paper  # one law

Columns: ``settle`` (first time the max formation error fell below
``metrics.settle_tolerance``, s; ``-``: never), ``min clearance`` (nearest agent-obstacle
distance, m), ``collisions`` (agent-obstacle / agent-agent contacts), ``links broken /
recovered`` (distinct links, after settling), ``transient breaks`` (link breaks before
settling), ``max arcs down`` (most arcs of A down at once after settling), ``restored``
(``formation_restored``), ``final error`` (max formation error at the end, m) and
``restore time`` (s after which the max error stayed within ``metrics.restore_tolerance``;
``-`` if it never did).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import table  # noqa: E402

import reformation as rf  # noqa: E402

SCENARIOS = ("paper-linear", "paper-circular", "paper-broken")
LAWS = ("paper", "corrected")
VARIANTS = {
    "single integrator": {},
    "unicycle (loose)": {"agents.dynamics": "unicycle"},
    "unicycle (gritsbot)": {"agents.dynamics": "unicycle", "agents.preset": "gritsbot"},
    "double integrator": {"agents.dynamics": "double_integrator"},
    "double integrator (a_max 0.5)": {"agents.dynamics": "double_integrator", "agents.max_acceleration": 0.5},
}
HEADER = ["scenario", "law", "dynamics", "settle [s]", "min clearance [m]", "collisions (obs / agent)",
          "links broken / recovered", "transient breaks", "max arcs down", "restored", "final error [m]",
          "restore time [s]"]


def row(scenario: str, law: str, variant: str) -> list:
    m = rf.simulate(rf.load_scenario(scenario, {"avoidance.law": law, **VARIANTS[variant]})).metrics
    restore, settle = m["restore_time"], m["settle_time"]
    return [scenario, law, variant, "-" if settle is None else f"{settle:.1f}", f"{m['min_clearance']:.3f}",
            f"{m['collisions']} / {m['agent_collisions']}", f"{m['links_broken']} / {m['links_recovered']}",
            m["transient_link_breaks"], m["max_simultaneous_outage"],
            "yes" if m["formation_restored"] else "**no**", f"{m['final_formation_error']:.1e}",
            "-" if restore is None else f"{restore:.1f}"]


def run(laws=LAWS, scenarios=SCENARIOS, variants=tuple(VARIANTS)) -> str:
    return table(HEADER, [row(s, law, v) for s in scenarios for law in laws for v in variants])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--law", choices=LAWS, action="append", help="only this law (repeatable)")
    args = parser.parse_args(argv)
    print(run(tuple(args.law) if args.law else LAWS))


if __name__ == "__main__":
    main()
