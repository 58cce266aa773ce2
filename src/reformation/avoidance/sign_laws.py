"""The paper's sign-based law (eqs. 4-8, Algorithm 1), its corrected variant, and ``none``.

Notation (docs/paper.md): ``P = p_o - p_i`` (obstacle minus agent), ``V = v_i - v_o``.

* eq. (5) as a cross product: ``d_m = |P x V| / |V|``; ``|V| ~ 0`` is no threat;
* eq. (7): ``L = (s H, -s J)`` with ``s = sgn(V_x P_y - V_y P_x)``, the sign that avoids
  (``cross_sign = "textbook"`` gives ``sgn(P_x V_y - P_y V_x)``, which steers into the obstacle);
* eq. (8), ``paper``: ``H = sgn(P_x V_x V_y)``, ``J = sgn(P_y V_y V_x)``;
  ``corrected``: ``H = sgn(V_y)``, ``J = sgn(V_x)`` (the ``sgn(P_l V_l)`` factor dropped);
* ``sgn(0) := +1`` throughout, so a head-on approach passes on one fixed side;
* eq. (4) with q-clipping: ``u_l = eta L_l / max(|l_i - l_o|, q)`` per axis;
* Algorithm 1 as if / elif / else: zero unless the obstacle is detected (``d_R <= R``,
  in the perception), ``d_m <= r``, and, with ``approach_gate``, approaching (``P . V > 0``).

Pushes of all gated obstacles add up.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reformation.core.geometry import norm2

from reformation.config.registry import register
from reformation.avoidance.base import AvoidanceLaw
from reformation.config.validation import boolean, number, one_of

__all__ = ["PaperLaw", "CorrectedLaw", "NoAvoidance", "sgn0", "miss_distance", "sign_push"]

_TINY = 1e-12


def sgn0(x: np.ndarray) -> np.ndarray:
    """Sign with ``sgn(0) := +1`` (the paper's tie break)."""
    return np.where(x >= 0, 1.0, -1.0)


def miss_distance(P: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Eq. (5) as ``|P x V| / |V|``; ``inf`` where ``|V|`` is (numerically) zero."""
    cross = P[..., 0] * V[..., 1] - P[..., 1] * V[..., 0]
    speed = norm2(V)
    return np.divide(np.abs(cross), speed, out=np.full(speed.shape, np.inf), where=speed > _TINY)


def sign_push(
    P: np.ndarray,
    V: np.ndarray,
    known: np.ndarray,
    *,
    gain: float,
    protection_radius: float,
    min_axis_distance: float,
    approach_gate: bool,
    cross_sign: str,
    axis_factor: bool,
) -> np.ndarray:
    """Per-(agent, obstacle) push of eqs. (4)-(8): ``P``, ``V`` ``(..., 2)``, ``known`` ``(...)``."""
    Px, Py, Vx, Vy = P[..., 0], P[..., 1], V[..., 0], V[..., 1]
    cross = Vx * Py - Vy * Px if cross_sign == "avoiding" else Px * Vy - Py * Vx
    s = sgn0(cross)
    if axis_factor:                                    # eq. (8) as printed
        H, J = sgn0(Px * Vx * Vy), sgn0(Py * Vy * Vx)
    else:                                              # corrected: drop sgn(P_l V_l)
        H, J = sgn0(Vy), sgn0(Vx)
    gate = known & (miss_distance(P, V) <= protection_radius)
    if approach_gate:
        gate &= (Px * Vx + Py * Vy) > 0
    L = np.stack([s * H, -s * J], axis=-1)             # eq. (7)
    denom = np.maximum(np.abs(P), min_axis_distance)   # q-clipping, one way
    return np.where(gate[..., None], gain * L / denom, 0.0)   # eq. (4)


def _relative(agent_pos, nominal_vel, perception):
    P = perception.position - agent_pos[:, :, None]
    V = nominal_vel[:, :, None] - perception.velocity
    return P, V


_PARAMS_DOC = """
    Parameters
    ----------
    gain : float
        eta > 0 of eq. (4), m^2/s per unit of L (the push is a velocity).
    protection_radius : float
        r > 0, the d_m gate.
    min_axis_distance : float
        q > 0, the clipping threshold of the per-axis denominator.
    approach_gate : bool
        Act only while approaching (P . V > 0). Lemma 1 claims this is implied by
        d_m <= r; it is not (a receding obstacle behind the agent). ``false`` runs
        the literal paper.
    cross_sign : {"avoiding", "textbook"}
        ``avoiding``: s = sgn(V_x P_y - V_y P_x), the reading that avoids;
        ``textbook``: s = sgn(P_x V_y - P_y V_x), which steers into the obstacle.
"""


@dataclass(frozen=True)
class _SignLaw(AvoidanceLaw):
    gain: float = field(default=0.5, metadata={"rule": number(gt=0), "unit": "m^2/s", "eq": "(4)"})
    protection_radius: float = field(default=0.8, metadata={"rule": number(gt=0), "unit": "m",
                                                            "eq": "(5), Algorithm 1",
                                                            "constraint": "> 0, < sensing.detection_radius"})
    min_axis_distance: float = field(default=0.5, metadata={"rule": number(gt=0), "unit": "m",
                                                            "eq": "(4) clipping, (9)"})
    approach_gate: bool = field(default=True, metadata={"rule": boolean, "eq": "(6), Lemma 1"})
    cross_sign: str = field(default="avoiding", metadata={"rule": one_of("avoiding", "textbook"), "eq": "(7)"})

    axis_factor = True
    rotation_equivariant = False
    family = "sign"                  # paper and corrected share their parameters
    pair_capable = True

    def pairwise(self, P, V, known):
        return sign_push(
            P, V, known,
            gain=self.gain, protection_radius=self.protection_radius,
            min_axis_distance=self.min_axis_distance, approach_gate=self.approach_gate,
            cross_sign=self.cross_sign, axis_factor=self.axis_factor,
        )

    def __call__(self, agent_pos, nominal_vel, perception):
        known = perception.known
        flat = np.flatnonzero(known)
        if 4 * flat.size < known.size:
            # few known pairs (the usual case): evaluate those only; the same numbers, as every
            # other pair contributes an exact 0
            B, N, M = known.shape
            agent = flat // M
            P = perception.position.reshape(-1, 2)[flat] - agent_pos.reshape(-1, 2)[agent]
            V = nominal_vel.reshape(-1, 2)[agent] - perception.velocity.reshape(-1, 2)[flat]
            out = np.zeros((B * N * M, 2))
            out[flat] = self.pairwise(P, V, np.ones(flat.size, bool))
            return out.reshape(B, N, M, 2).sum(axis=2)
        P, V = _relative(agent_pos, nominal_vel, perception)
        return self.pairwise(P, V, known).sum(axis=2)

    def pair_push(self, agent_pos, nominal_vel, pairs):
        """The push from a :class:`reformation.core.sensing.PairPerception`: eqs. (4)-(8) on the
        known pairs only, summed per agent."""
        P = pairs.position - pairs.gather(agent_pos)
        V = pairs.gather(nominal_vel) - pairs.velocity
        return pairs.scatter_sum(self.pairwise(P, V, np.ones(len(P), bool)))


@register("paper")
@dataclass(frozen=True)
class PaperLaw(_SignLaw):
    __doc__ = "The paper's law, eqs. (4)-(8) and Algorithm 1, read as docs/paper.md says." + _PARAMS_DOC
    reference = "Wang, Li, Yu, He, Guan, eqs. (4)-(8), Algorithm 1"
    axis_factor = True


@register("corrected")
@dataclass(frozen=True)
class CorrectedLaw(_SignLaw):
    __doc__ = ("The paper's law with H = sgn(V_y), J = sgn(V_x): the push always has a positive "
               "component away from the relative-motion line, so d_m increases." + _PARAMS_DOC)
    reference = "docs/paper.md, 'Eqs. (7)-(8) and Theorem 1'"
    axis_factor = False


@register("none")
@dataclass(frozen=True)
class NoAvoidance(AvoidanceLaw):
    """No avoidance: the formation law alone."""

    reference = "baseline"
    rotation_equivariant = True
    pair_capable = True

    def __call__(self, agent_pos, nominal_vel, perception):
        return np.zeros_like(agent_pos)

    def pair_push(self, agent_pos, nominal_vel, pairs):
        return np.zeros_like(agent_pos)
