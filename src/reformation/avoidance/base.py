"""What every avoidance law is: :class:`AvoidanceLaw`, and what it sees: :class:`LawContext`.

A law is a frozen dataclass whose fields are its parameters, subclassing
:class:`AvoidanceLaw`. The simulator calls one method,

``law.push(agent_pos, nominal_vel, perception, context) -> (u_obs, infeasible)``

=============  ==============  ==========================================================
argument       shape           meaning
=============  ==============  ==========================================================
agent_pos      (B, N, 2)       positions of the agents, m
nominal_vel    (B, N, 2)       the pre-avoidance (formation plus leader drive) velocity
perception     (B, N, M, ...)  a :class:`reformation.core.sensing.Perception`, or a
                               :class:`~reformation.core.sensing.PairPerception` (known
                               (agent, obstacle) pairs only, large swarms)
context        -               a :class:`LawContext`: step, radii, current velocity
u_obs          (B, N, 2)       the push, a velocity added to the nominal one
infeasible     (B, N) or None  agents for which the law found no safe command
=============  ==============  ==========================================================

The base class gives the defaults: a law that only defines ``__call__(agent_pos,
nominal_vel, perception) -> u_obs`` on the padded perception is complete (it never reports
infeasibility); a law that can work on pairs overrides :meth:`AvoidanceLaw.pair_push`
and sets ``pair_capable = True``; a law that can fail overrides :meth:`AvoidanceLaw.push`.
No dispatch by ``hasattr``: what a law can do is declared on its class.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from reformation.core.sensing import PairPerception

__all__ = ["AvoidanceLaw", "LawContext", "dense_perception"]


@dataclass(frozen=True)
class LawContext:
    """What a law may read besides the perception, fixed for a run except ``velocity``.

    Parameters
    ----------
    dt : float
        ``simulation.dt``, s.
    agent_radius : float
        ``agents.collision_radius``, m.
    detection_radius : float
        ``sensing.detection_radius``, m.
    velocity : ndarray, shape (B, N, 2), optional
        The agents' current velocity where the dynamics keeps one in its state (the double
        integrator's velocity, the unicycle's controlled-point velocity at the end of the
        last step); ``None`` for single integrators, whose velocity is what
        they are commanded.
    """

    dt: float
    agent_radius: float
    detection_radius: float
    velocity: np.ndarray | None = None


def dense_perception(perception):
    """The padded ``(B, N, K)`` :class:`~reformation.core.sensing.Perception` of a pair or dense perception."""
    return perception.padded() if isinstance(perception, PairPerception) else perception


class AvoidanceLaw:
    """Base class of the avoidance laws (see the module docstring for the call)."""

    name: ClassVar[str] = ""                  # set by ``register``
    reference: ClassVar[str] = ""
    family: ClassVar[str | None] = None       # laws of one family share parameter names (``switch_law``)
    rotation_equivariant: ClassVar[bool] = False
    agent_interaction: ClassVar[bool] = False  # pushes without any obstacle known (reciprocal among agents)
    pair_capable: ClassVar[bool] = False       # ``pair_push`` works on a PairPerception
    #: The radius inside which the law acts (sign laws); ``None``: the law has none, and the
    #: metrics count time within ``sensing.detection_radius`` instead.
    protection_radius: float | None = None

    def resolve(self, context: LawContext) -> "AvoidanceLaw":
        """This law with every parameter left to the run (``None``) taken from ``context``;
        the model builds its law through this once. The default: nothing to resolve."""
        return self

    def __call__(self, agent_pos: np.ndarray, nominal_vel: np.ndarray, perception) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} must define __call__(agent_pos, nominal_vel, perception)")

    def pair_push(self, agent_pos: np.ndarray, nominal_vel: np.ndarray, pairs: PairPerception) -> np.ndarray:
        """The push from the known pairs only; the default pads them (``pair_capable = False``)."""
        return self(agent_pos, nominal_vel, pairs.padded())

    def push(self, agent_pos: np.ndarray, nominal_vel: np.ndarray, perception,
             context: LawContext | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """``(u_obs, infeasible)``: the push, and ``None`` for a law that cannot fail."""
        if isinstance(perception, PairPerception):
            if self.pair_capable:
                return self.pair_push(agent_pos, nominal_vel, perception), None
            perception = perception.padded()
        return self(agent_pos, nominal_vel, perception), None
