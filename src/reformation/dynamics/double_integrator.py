r"""Double integrator: the agents carry a velocity and are commanded an acceleration.

.. math::

    \dot p = v, \qquad \dot v = a, \qquad
    a = \mathrm{sat}\bigl(k (u - v), a_{max}\bigr), \quad \mathrm{sat}(x, m) = x \min(1, m / |x|),

a proportional tracking law of the desired velocity ``u`` with gain ``k``
(``velocity_gain``), saturated in norm (the direction kept) at ``max_acceleration``. The
step is semi-implicit Euler:

.. math::

    v' = v + dt\,a \;(\text{then } |v'| \le v_{max} \text{ by norm scaling, if } v_{max}
    \text{ is given}), \qquad p' = p + dt\,v'.

For ``u`` held constant the tracking error ``e = u - v`` becomes
``e' = e (1 - dt min(k, a_max / |e|))`` (before the speed cap): a non-negative multiple of
``e`` when ``k dt <= 1`` (``v`` approaches ``u`` without overshoot within one step), a
contraction while ``k dt < 2`` (``|1 - c| < 1`` for ``0 < c <= k dt``), and a growing
oscillation beyond: :func:`reformation.dynamics.base.check_step` rejects ``k dt >= 2``.
The velocity starts at zero.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from reformation.config.validation import InputError, number, optional
from reformation.dynamics.base import DynamicsState, check_positions, register_dynamics, saturate_norm

__all__ = ["DoubleIntegrator"]

_POS = number(gt=0)


def _f(default, rule, doc=""):
    return field(default=default, metadata={"rule": rule, "doc": doc})


@register_dynamics("double_integrator")
@dataclass(frozen=True, kw_only=True)
class DoubleIntegrator:
    """Point mass tracking the desired velocity through a saturated acceleration (module docstring).

    Parameters
    ----------
    max_acceleration : float, optional
        ``|a|`` limit, m/s^2, > 0; ``None``: no limit.
    velocity_gain : float
        ``k``, 1/s, > 0: the tracking law's gain; ``k dt`` must be < 2 (:meth:`check_step`),
        ``k dt <= 1`` tracks without overshoot.
    max_speed : float, optional
        ``|v|`` limit, m/s, > 0, by norm scaling after each step; ``None``: no limit.

    Notes
    -----
    The state keeps ``positions`` and ``velocities`` ``(B, N, 2)``; ``headings`` is ``None``.
    :meth:`current_velocity` is the state velocity (what a law that reasons about the agents'
    own motion, e.g. ORCA, should see).
    """

    name: ClassVar[str] = "double_integrator"
    reference: ClassVar[str] = "semi-implicit Euler of p' = v, v' = sat(k (u - v), a_max)"

    max_acceleration: float | None = _f(None, optional(_POS), "|a| limit, m/s^2 (none if absent)")
    velocity_gain: float = _f(5.0, _POS, "gain k of a = k (u - v), 1/s; k * simulation.dt < 2")
    max_speed: float | None = _f(None, optional(_POS), "|v| limit, m/s (none if absent)")

    def init(self, positions: np.ndarray, headings: np.ndarray | None = None) -> DynamicsState:
        """At rest at ``positions`` ``(B, N, 2)``, m; ``headings`` is ignored (a point has none)."""
        positions = check_positions(positions)
        return DynamicsState(positions=positions, velocities=np.zeros_like(positions))

    def command(self, state: DynamicsState, desired_velocity: np.ndarray) -> np.ndarray:
        """The acceleration ``sat(k (u - v), max_acceleration)`` ``(B, N, 2)`` for ``u`` ``(B, N, 2)``."""
        return saturate_norm(self.velocity_gain * (np.asarray(desired_velocity, dtype=float) - state.velocities),
                             self.max_acceleration)

    def integrate(self, state: DynamicsState, command: np.ndarray, dt: float) -> tuple[DynamicsState, np.ndarray]:
        """Semi-implicit Euler step under the acceleration ``command`` ``(B, N, 2)``, applied as given.

        Returns
        -------
        state : DynamicsState
            ``v' = cap(v + dt a, max_speed)``, ``p' = p + dt v'``.
        applied_velocity : ndarray, shape (B, N, 2)
            ``v'``, the point's displacement over the step / dt.
        """
        velocities = saturate_norm(state.velocities + dt * command, self.max_speed)
        return DynamicsState(positions=state.positions + dt * velocities, velocities=velocities), velocities

    def current_velocity(self, state: DynamicsState) -> np.ndarray:
        """The state velocity ``(B, N, 2)``."""
        return state.velocities

    def check_step(self, dt: float, *, path: str = "agents", dt_field: str = "simulation.dt") -> None:
        """``InputError`` unless ``velocity_gain * dt < 2`` (the tracking step contracts)."""
        h = self.velocity_gain * dt
        if not h < 2:
            raise InputError(f"{path}.velocity_gain * {dt_field} must be < 2 for a stable step; "
                             f"got {self.velocity_gain} * {dt} = {h:.6g}")
