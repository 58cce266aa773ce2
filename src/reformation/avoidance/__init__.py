"""Avoidance laws behind one interface, looked up by name.

A law is a frozen dataclass of its parameters subclassing
:class:`reformation.avoidance.base.AvoidanceLaw`; the simulator calls

``law.push(agent_pos, nominal_vel, perception, context) -> (u_obs, infeasible)``

with ``agent_pos`` and ``nominal_vel`` ``(B, N, 2)``, ``perception`` a
:class:`reformation.core.sensing.Perception` (``(B, N, M, ...)``) or, for large swarms, a
:class:`~reformation.core.sensing.PairPerception`, ``context`` a
:class:`~reformation.avoidance.base.LawContext` (step, radii, current velocity), and the push
``u_obs`` ``(B, N, 2)``, a velocity added to the nominal one; ``infeasible`` ``(B, N)`` marks
agents for which the law found no safe command (``None`` for laws that cannot fail), which
the metrics count (``infeasible_steps``). ``nominal_vel`` is the pre-avoidance velocity
(formation term plus leader drive), so the relative velocity ``V = v_i - v_o`` does not
chatter with the push (docs/paper.md, eqs. 7-8). A law that defines only ``__call__(agent_pos,
nominal_vel, perception) -> u_obs`` gets the rest from the base class.

Register a new law with :func:`register`; every registered law must pass
:func:`reformation.avoidance.checker.check_law`.
"""

from __future__ import annotations

from reformation.config.registry import law_class, law_names, make_law, register, switch_law, unregister

__all__ = ["register", "unregister", "law_names", "law_class", "make_law", "switch_law", "apply_law"]


def apply_law(law, agent_pos, nominal_vel, perception, context=None):
    """``(u_obs, infeasible)`` of ``law`` (an :class:`~reformation.avoidance.base.AvoidanceLaw`)
    for a dense or a pair perception: ``law.push``; ``infeasible`` is ``None`` for laws that
    cannot fail."""
    return law.push(agent_pos, nominal_vel, perception, context)


from reformation.avoidance import sign_laws as _sign_laws  # noqa: E402,F401  (registers paper, corrected, none)
from reformation.avoidance import apf as _apf, cbf as _cbf, orca as _orca  # noqa: E402,F401  (registers apf, cbf, orca)
