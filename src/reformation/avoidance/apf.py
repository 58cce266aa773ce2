"""Artificial potential field: Khatib's repulsive potential against the perceived obstacles.

Notation: ``X = p_i - p_o`` (agent minus obstacle, the opposite of the paper's ``P``),
``rho = |X|``, ``e = X / rho``, ``V = v_i - v_o`` with ``v_i`` the nominal velocity.

* Khatib (1986), eq. (18)-(19): ``U = 1/2 k (1/rho - 1/rho0)^2`` for ``rho <= rho0``, else 0;
  the push is ``-grad U = k (1/rho - 1/rho0) / rho^2 * e``;
* moving-obstacle term (our extension, in the spirit of Ge and Cui 2002): the same direction,
  scaled by the approach speed ``s = max(0, -e . V)``: ``k_v s (1/rho - 1/rho0) e``;
* the pushes of all known obstacles within ``rho0`` add up; the sum is capped at ``max_speed``.

The push is a velocity (a first-order, single-integrator reading of the potential force).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reformation.config.registry import register
from reformation.avoidance.base import AvoidanceLaw, with_wall_segments
from reformation.config.validation import number

__all__ = ["PotentialFieldLaw", "repulsive_push", "MIN_DISTANCE", "cap_norm"]

# Floor of rho in the magnitude (m): keeps 1/rho^3 finite when the agent sits on an obstacle.
# The direction e is exact for any rho > 0 and zero at rho = 0 (no direction is defined there).
MIN_DISTANCE = 1e-6


def cap_norm(u: np.ndarray, limit: float) -> np.ndarray:
    """Scale each vector of ``u`` ``(..., 2)`` down to norm ``limit`` where it is longer."""
    norm = np.hypot(u[..., 0], u[..., 1])
    scale = np.where(norm > limit, limit / np.where(norm > limit, norm, 1.0), 1.0)
    return u * scale[..., None]


def repulsive_push(
    X: np.ndarray,
    V: np.ndarray,
    known: np.ndarray,
    *,
    gain: float,
    influence_distance: float,
    velocity_gain: float,
) -> np.ndarray:
    """Per-(agent, obstacle) repulsion, before the cap.

    Parameters
    ----------
    X : ndarray, shape (..., 2)
        ``p_i - p_o``, m.
    V : ndarray, shape (..., 2)
        ``v_i - v_o``, m/s.
    known : ndarray of bool, shape (...)
        Obstacles the agent perceives.
    gain, influence_distance, velocity_gain : float
        ``k`` (m^4/s), ``rho0`` (m), ``k_v`` (m); see :class:`PotentialFieldLaw`.

    Returns
    -------
    ndarray, shape (..., 2)
        ``[k / rho^2 + k_v s] (1/rho - 1/rho0) e`` within ``rho0`` of a known obstacle, else 0,
        with ``s = max(0, -e . V)`` the approach speed.

    Examples
    --------
    >>> repulsive_push(np.array([0.5, 0.0]), np.zeros(2), np.array(True),
    ...                gain=1.0, influence_distance=1.0, velocity_gain=0.0)
    array([4., 0.])
    """
    rho = np.hypot(X[..., 0], X[..., 1])
    e = X / np.where(rho > 0, rho, 1.0)[..., None]                # 0 where rho = 0
    rho_f = np.maximum(rho, MIN_DISTANCE)
    excess = 1.0 / rho_f - 1.0 / influence_distance               # >= 0 inside rho0
    magnitude = gain * excess / rho_f**2                           # Khatib, -dU/drho
    if velocity_gain > 0:
        approach = np.maximum(0.0, -(e[..., 0] * V[..., 0] + e[..., 1] * V[..., 1]))
        magnitude = magnitude + velocity_gain * approach * excess
    inside = known & (rho <= influence_distance)
    return np.where(inside[..., None], magnitude[..., None] * e, 0.0)


@register("apf")
@dataclass(frozen=True)
class PotentialFieldLaw(AvoidanceLaw):
    r"""Khatib's repulsive artificial potential field against the perceived obstacles.

    For agent ``i`` and each known obstacle ``o`` with ``X = p_i - p_o``, ``rho = |X|``,
    ``e = X / rho`` and ``V = v_i - v_o`` (nominal agent velocity minus perceived obstacle
    velocity):

    .. math::

        U_o = \tfrac12 k \left(\frac1\rho - \frac1{\rho_0}\right)^2 \quad (\rho \le \rho_0),
        \qquad
        u_o = -\nabla U_o = k \left(\frac1\rho - \frac1{\rho_0}\right) \frac{1}{\rho^2} e
              + k_v \max(0, -e \cdot V) \left(\frac1\rho - \frac1{\rho_0}\right) e,

    ``u_o = 0`` for ``rho > rho0``; ``u = sum_o u_o``, scaled down to ``|u| <= max_speed``.

    Parameters
    ----------
    gain : float
        ``k > 0``, m^4/s (the push is a velocity). Default 0.05: 0.39 m/s at 0.4 m from an
        obstacle with ``rho0 = 0.8``.
    influence_distance : float
        ``rho0 > 0``, m, the distance beyond which an obstacle is ignored. Default 0.8 m (the
        paper's protection radius; obstacles are perceived within the detection radius only,
        so a ``rho0`` above it acts as the detection radius).
    velocity_gain : float
        ``k_v >= 0``, m. Repulsion proportional to the approach speed ``max(0, -e . V)``, along
        ``e``, with the same ``(1/rho - 1/rho0)`` profile so it vanishes continuously at
        ``rho0``. This term is our extension (moving-obstacle potentials go back to Ge and Cui
        2002, whose potential has a different form). Default 0: Khatib's static field.
    max_speed : float
        ``> 0``, m/s, cap on ``|u|`` (the sum over obstacles). Default 10.0, which in practice
        only bounds the push very near an obstacle (``inf`` is not a TOML value).

    Notes
    -----
    ``rho`` is floored at :data:`MIN_DISTANCE` (1e-6 m) in the magnitude; the direction ``e``
    is exact for ``rho > 0``. An agent exactly on an obstacle (``rho = 0``) gets no push from
    it: no direction is defined there.

    References
    ----------
    O. Khatib, "Real-time obstacle avoidance for manipulators and mobile robots",
    Int. J. Robotics Research 5(1), 90-98, 1986. S. S. Ge and Y. J. Cui, "Dynamic motion
    planning for mobile robots using potential field method", Autonomous Robots 13, 207-222,
    2002.

    Examples
    --------
    >>> from reformation.core.sensing import Perception
    >>> law = PotentialFieldLaw(gain=1.0, influence_distance=1.0)
    >>> obs = Perception(position=np.array([[[[0.5, 0.0]]]]), velocity=np.zeros((1, 1, 1, 2)),
    ...                  known=np.ones((1, 1, 1), bool))
    >>> law(np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), obs)   # k (2 - 1) / 0.25 = 4, away
    array([[[-4.,  0.]]])
    """

    gain: float = field(default=0.05, metadata={"rule": number(gt=0)})
    influence_distance: float = field(default=0.8, metadata={"rule": number(gt=0)})
    velocity_gain: float = field(default=0.0, metadata={"rule": number(ge=0)})
    max_speed: float = field(default=10.0, metadata={"rule": number(gt=0)})

    reference = "Khatib 1986 (repulsive potential); velocity term: our extension"
    rotation_equivariant = True
    pair_capable = True

    def __call__(self, agent_pos, nominal_vel, perception):
        X = agent_pos[:, :, None] - perception.position
        V = nominal_vel[:, :, None] - perception.velocity
        u = repulsive_push(X, V, perception.known, gain=self.gain, influence_distance=self.influence_distance,
                           velocity_gain=self.velocity_gain).sum(axis=2)
        return cap_norm(u, self.max_speed)

    def push(self, agent_pos, nominal_vel, perception, context=None):
        """``(u_obs, None)``; against walls, each wall segment's nearest point within the detection
        radius is an obstacle at rest (:func:`~reformation.avoidance.base.with_wall_segments`)."""
        return super().push(agent_pos, nominal_vel, with_wall_segments(perception, agent_pos, context), context)

    def pair_push(self, agent_pos, nominal_vel, pairs):
        """The push from a :class:`reformation.core.sensing.PairPerception`, known pairs only."""
        X = pairs.gather(agent_pos) - pairs.position
        V = pairs.gather(nominal_vel) - pairs.velocity
        u = repulsive_push(X, V, np.ones(len(X), bool), gain=self.gain, influence_distance=self.influence_distance,
                           velocity_gain=self.velocity_gain)
        return cap_norm(pairs.scatter_sum(u), self.max_speed)
