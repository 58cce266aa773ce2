"""The security claim, measured: what intruders do to the formation.

An intruder is an agent outside A that broadcasts a forged formation reference from
within range of the formation. Under the paper's whitelist rule (eq. 11) no agent admits
it, so every command is bit-identical to the run without it. Under ``trust = "open"``
(admit any sender within R_c) it enters A'(k) and pulls the formation.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from reformation.config.scenario import Scenario
from reformation.sim import simulate

__all__ = ["intruder_effect"]


def intruder_effect(scenario: Scenario) -> dict:
    """Deviation of each agent from the same run without the intruders.

    Returns ``intruder_deviation_max`` and ``intruder_deviation_final`` (lists over agents,
    m) and ``bit_identical`` (every recorded position equal).
    """
    with_them = simulate(scenario).trajectory["positions"][:, 0]
    without = simulate(dataclasses.replace(scenario, intruders=())).trajectory["positions"][:, 0]
    dev = np.linalg.norm(with_them - without, axis=-1)
    return {
        "intruder_deviation_max": [float(x) for x in dev.max(axis=0)],
        "intruder_deviation_final": [float(x) for x in dev[-1]],
        "bit_identical": bool(np.array_equal(with_them, without)),
    }
