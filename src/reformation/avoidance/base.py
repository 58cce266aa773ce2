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

__all__ = ["AvoidanceLaw", "LawContext", "dense_perception", "with_wall_segments"]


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
    walls : reformation.core.walls.Walls, optional
        The scenario's walls (``None``: none). Every law also perceives each wall's nearest
        point within the detection radius as an obstacle at rest (the last
        ``perception.walls`` slots); a law that treats walls by their segments reads them
        here and drops those slots (``perception.without_walls()``).
    reactive : ndarray of bool, shape (N,) or (B, N), optional
        Agents that avoid (``None``: all). The others keep their nominal velocity (the
        simulator zeroes their push) and ORCA takes all of the responsibility toward them.
    """

    dt: float
    agent_radius: float
    detection_radius: float
    velocity: np.ndarray | None = None
    walls: object = None
    reactive: np.ndarray | None = None


def with_wall_segments(perception, agent_pos, context: "LawContext | None"):
    """``perception`` with each wall's nearest point replaced by the nearest points of the wall's
    segments within the detection radius (:func:`reformation.core.walls.segment_perception`), at
    rest: what a law that works on points (a potential, a barrier) needs to be exact against a
    wall's every side. Unchanged without walls."""
    if context is None or context.walls is None or not perception.walls:
        return perception
    from reformation.core.sensing import PairPerception, with_wall_pairs, with_walls
    from reformation.core.walls import segment_pairs, segment_perception

    walls = context.walls
    if isinstance(perception, PairPerception):           # large swarms: pairs, no (B, N, K) array
        B, N = agent_pos.shape[:2]
        point, key, q = segment_pairs(agent_pos.reshape(B * N, 2), walls, context.detection_radius)
        episode, agent = np.divmod(point, N)
        return with_wall_pairs(perception.without_walls(), 2 * walls.n_segments + 2 * walls.count, episode, agent,
                               key, q)
    position, known = segment_perception(agent_pos, walls, context.detection_radius)
    return with_walls(perception.without_walls(), position, known)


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
