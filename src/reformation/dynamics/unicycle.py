r"""Unicycle (differential-drive robot) driven through Robotarium's near-identity diffeomorphism.

The robot's axle centre ``a`` and heading ``theta`` follow the unicycle kinematics

.. math::

    \dot a = v\,h(\theta), \qquad \dot\theta = \omega, \qquad h(\theta) = (\cos\theta, \sin\theta),

with linear speed ``v`` and turn rate ``omega``. The simulator drives the point
``p = a + l h(theta)`` at distance ``l`` (``projection_distance``) ahead of the axle, whose
velocity is

.. math::

    \dot p = v\,h + l\omega\,h^\perp, \qquad h^\perp(\theta) = (-\sin\theta, \cos\theta),

an invertible map of ``(v, omega)`` for ``l > 0``. A desired velocity ``u`` of the point is
therefore met by

.. math::

    v = \cos\theta\,u_x + \sin\theta\,u_y, \qquad
    \omega = (-\sin\theta\,u_x + \cos\theta\,u_y) / l,

(Robotarium, ``rps/utilities/transformations.py``, ``create_si_to_uni_mapping`` ->
``si_to_uni_dyn``; the reverse map is ``create_uni_to_si_dynamics`` -> ``uni_to_si_dyn``),
then ``|v| <= max_speed`` and ``|omega| <= max_turn_rate``, each clipped on its own. Clipping
the two channels apart changes the direction of the point's velocity, not only its length,
whenever one of them saturates; that is what Robotarium does (``si_to_uni_dyn`` clips
``omega`` at ``angular_velocity_limit``, ``RobotariumABC.set_velocities`` clips ``v`` and
``omega`` at the robot's limits). Robotarium's further wheel-speed threshold is not modelled.

The step integrates the kinematics exactly for ``(v, omega)`` held over ``dt``
(``phi = omega dt``):

.. math::

    a' = a + \frac{v}{\omega}\bigl(\sin(\theta+\phi) - \sin\theta,\;
                                    -\cos(\theta+\phi) + \cos\theta\bigr)
       = a + v\,dt\,\mathrm{sinc}(\phi/2)\,h(\theta + \phi/2), \qquad \theta' = \theta + \phi,

the second form (``sinc x = sin x / x``, 1 at 0) with no division by ``omega`` and no jump
at small ``omega``: a straight line at ``omega = 0``. The point moves by

.. math::

    p' - p = dt\,\mathrm{sinc}(\phi/2)\,R(\phi/2)\,\dot p(0)

(``R`` the rotation; ``l (h(theta') - h(theta)) = l phi sinc(phi/2) h^\perp(theta + phi/2)``),
which is how :meth:`Unicycle.integrate` computes it; the state keeps the point and the
heading, wrapped to ``(-pi, pi]``, and the axle is derived (:meth:`Unicycle.axle_positions`).
Robotarium itself steps the poses by explicit Euler (``rps/robotarium.py``, ``step``).

**Approach to the single integrator.** For a constant ``(v, omega)`` the point's velocity
turns at the rate ``omega`` with constant length, ``\dot p(t) = R(omega t) \dot p(0)``, so
``|\ddot p| = |omega| |\dot p(0)|`` and one step moves the point by

.. math::

    \bigl| (p' - p) - dt\,\dot p(0) \bigr| \le \tfrac12 |\omega|\,|\dot p(0)|\,dt^2
    \le \frac{|u|^2 dt^2}{2 l}

(the last with loose limits, where ``\dot p(0) = u`` and ``|omega| = |h^\perp \cdot u| / l <=
|u| / l``). The first bound is tight to first order in ``phi``: the error is
``|\dot p(0)| dt f(phi)`` with ``f(phi)^2 = (2 - 2 cos phi - 2 phi sin phi + phi^2) / phi^2
>= phi^2 / 4 - phi^4 / 72`` for ``|phi| <= 1`` (an alternating series of decreasing terms).
Over a closed loop ``u = -k (p - target)`` with ``0 < k dt <= 1`` and ``k dt |p_0 - target| / l <=
2 pi / 3`` (so every step contracts ``|p - target|``: ``|1 - k dt sinc(psi) e^{i psi}| <= 1`` for
``|psi| = |phi| / 2 <= pi / 3``), the point stays within

.. math::

    \max_k |p_k - q_k| \le \frac{k\,dt\,|p_0 - \mathrm{target}|^2}{2 l}

of the single integrator's ``q_k`` from the same start: the per-step errors
``dt^2 |u_j|^2 / (2 l) <= dt^2 k^2 |p_0 - target|^2 / (2 l)`` pass through the contraction
``q - target -> (1 - k dt)(q - target)`` and sum to at most ``1 / (k dt)`` times one of them. The
unicycle's point thus approaches the single integrator linearly as ``dt -> 0`` and as
``l`` grows (``tests/dynamics/test_dynamics.py`` tests both bounds).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from reformation.config.validation import number, optional
from reformation.dynamics.base import DynamicsState, check_positions, initial_headings, register_dynamics, wrap_angle

__all__ = ["Unicycle", "GRITSBOT"]

# Robotarium's GRITSbot limits, from rps/robotarium_abc.py (RobotariumABC.__init__):
#   max_linear_velocity = 0.2 m/s; wheel_radius r = 0.016 m; robot_diameter d = 0.11 m;
#   max_angular_velocity = 2 * (r / d) * (max_linear_velocity / r).
# The derivation: a wheel turns at most at max_linear_velocity / r rad/s; turning in place
# with the wheels at +-that rate gives omega = 2 r (max_linear_velocity / r) / d, with the
# robot's diameter d as the wheel separation, = 2 * 0.2 / 0.11 = 3.636 rad/s (3.64 rounded).
# (Robotarium's wheel-speed model _uni_to_diff uses base_length 0.105 m instead; with it the
# in-place limit would be 2 * 0.2 / 0.105 = 3.81 rad/s, so 3.64 is the stricter.) The
# projection distance 0.05 m is create_si_to_uni_mapping's default. Robotarium's step is
# time_step = 0.033 s.
_GRITSBOT_WHEEL_RADIUS = 0.016
_GRITSBOT_DIAMETER = 0.11
_GRITSBOT_MAX_SPEED = 0.2
GRITSBOT = dict(
    max_speed=_GRITSBOT_MAX_SPEED,
    max_turn_rate=2 * (_GRITSBOT_WHEEL_RADIUS / _GRITSBOT_DIAMETER) * (_GRITSBOT_MAX_SPEED / _GRITSBOT_WHEEL_RADIUS),
    projection_distance=0.05,
)

_POS = number(gt=0)


def _f(default, rule, doc=""):
    return field(default=default, metadata={"rule": rule, "doc": doc})


def _sinc(x: np.ndarray) -> np.ndarray:
    """``sin(x) / x``, 1 at 0 (``np.sinc`` is the normalised ``sin(pi x) / (pi x)``)."""
    return np.sinc(x / np.pi)


@register_dynamics("unicycle")
@dataclass(frozen=True, kw_only=True)
class Unicycle:
    r"""Unicycle driven at the point ``l`` ahead of its axle (see the module docstring).

    Parameters
    ----------
    projection_distance : float
        ``l``, m, > 0: how far ahead of the axle the controlled point sits. Robotarium's
        default 0.05 m.
    max_speed : float, optional
        ``|v|`` limit, m/s, > 0; ``None``: no limit.
    max_turn_rate : float, optional
        ``|omega|`` limit, rad/s, > 0; ``None``: no limit (Robotarium's
        ``angular_velocity_limit``).

    ``make_dynamics("unicycle", preset="gritsbot")`` gives Robotarium's GRITSbot
    (:data:`GRITSBOT`: 0.2 m/s, 3.636 rad/s, l = 0.05 m).

    Notes
    -----
    The state keeps the controlled point ``positions`` ``(B, N, 2)`` and the ``headings``
    ``(B, N)``, and ``velocities`` ``(B, N, 2)``, the point's velocity at the end of the last
    step (zero at the start; what ORCA reads as the current velocity). :meth:`init` takes the controlled points; use
    :meth:`state_from_axle` to start from axle positions (Robotarium's poses).
    """

    name: ClassVar[str] = "unicycle"
    reference: ClassVar[str] = ("Robotarium rps/utilities/transformations.py: create_si_to_uni_mapping, "
                                "create_uni_to_si_dynamics")
    presets: ClassVar[dict] = {"gritsbot": GRITSBOT}

    projection_distance: float = _f(0.05, _POS, "distance l of the controlled point ahead of the axle, m")
    max_speed: float | None = _f(None, optional(_POS), "|v| limit, m/s (none if absent)")
    max_turn_rate: float | None = _f(None, optional(_POS), "|omega| limit, rad/s (none if absent)")

    # --- state --------------------------------------------------------------------

    def init(self, positions: np.ndarray, headings: np.ndarray | None = None) -> DynamicsState:
        """The state with the controlled points at ``positions``.

        Parameters
        ----------
        positions : ndarray, shape (B, N, 2)
            Controlled points ``p``, m (the axles sit ``l`` behind them).
        headings : ndarray, shape (N,) or (B, N), optional
            rad, wrapped to ``(-pi, pi]``; default 0 rad (facing +x) for every agent.
        """
        positions = check_positions(positions)
        return DynamicsState(positions=positions, headings=initial_headings(positions, headings),
                             velocities=np.zeros_like(positions))

    def state_from_axle(self, axle: np.ndarray, headings: np.ndarray | None = None) -> DynamicsState:
        """The state of robots with their axles at ``axle`` ``(B, N, 2)``: ``p = a + l h(theta)``."""
        axle = check_positions(axle)
        theta = initial_headings(axle, headings)
        return DynamicsState(positions=axle + self.projection_distance * _heading_vectors(theta), headings=theta,
                             velocities=np.zeros_like(axle))

    def axle_positions(self, state: DynamicsState) -> np.ndarray:
        """The axle centres ``a = p - l h(theta)``, ``(B, N, 2)``."""
        return state.positions - self.projection_distance * _heading_vectors(state.headings)

    # --- step ---------------------------------------------------------------------

    def command(self, state: DynamicsState, desired_velocity: np.ndarray) -> np.ndarray:
        """``(v, omega)`` ``(B, N, 2)`` that drive the point at ``desired_velocity`` ``u`` ``(B, N, 2)``.

        ``v = cos(theta) u_x + sin(theta) u_y``, ``omega = (-sin(theta) u_x + cos(theta) u_y) / l``
        (Robotarium's ``si_to_uni_dyn``), then ``v`` clipped to ``[-max_speed, max_speed]`` and
        ``omega`` to ``[-max_turn_rate, max_turn_rate]``, each channel on its own.
        """
        u = np.asarray(desired_velocity, dtype=float)
        c, s = np.cos(state.headings), np.sin(state.headings)
        v = c * u[..., 0] + s * u[..., 1]
        w = (-s * u[..., 0] + c * u[..., 1]) / self.projection_distance
        if self.max_speed is not None:
            v = np.clip(v, -self.max_speed, self.max_speed)
        if self.max_turn_rate is not None:
            w = np.clip(w, -self.max_turn_rate, self.max_turn_rate)
        return np.stack([v, w], axis=-1)

    def point_velocity(self, state: DynamicsState, command: np.ndarray) -> np.ndarray:
        """The point's velocity ``v h + l omega h^perp`` ``(B, N, 2)`` under ``command`` ``(v, omega)``
        ``(B, N, 2)`` at the state's headings: Robotarium's ``uni_to_si_dyn``."""
        return _rotate_scaled(command[..., 0], self.projection_distance * command[..., 1], state.headings, 1.0)

    def integrate(self, state: DynamicsState, command: np.ndarray, dt: float) -> tuple[DynamicsState, np.ndarray]:
        """Exact step of the kinematics under ``command`` held over ``dt``.

        Parameters
        ----------
        state : DynamicsState
            ``positions`` ``(B, N, 2)`` (the points) and ``headings`` ``(B, N)``.
        command : ndarray, shape (B, N, 2)
            ``(v, omega)``, m/s and rad/s, applied as given (:meth:`command` saturates).
        dt : float
            Step, s.

        Returns
        -------
        state : DynamicsState
            ``p' = p + dt w``, ``theta' = wrap(theta + omega dt)``, and ``velocities`` the point's
            velocity at the end of the step, ``v h(theta') + l omega h^perp(theta')`` (the real
            current velocity a law such as ORCA reads at the next step).
        applied_velocity : ndarray, shape (B, N, 2)
            ``w = (p' - p) / dt = sinc(phi/2) R(phi/2) (v h + l omega h^perp)`` with
            ``phi = omega dt``: the axle moving on its arc plus the point swinging round it.
        """
        v, w = command[..., 0], command[..., 1]
        phi = w * dt
        half = state.headings + 0.5 * phi
        applied = _rotate_scaled(v, self.projection_distance * w, half, _sinc(0.5 * phi))
        positions = state.positions + dt * applied
        headings = wrap_angle(state.headings + phi)
        now = _rotate_scaled(v, self.projection_distance * w, headings, 1.0)
        return DynamicsState(positions=positions, headings=headings, velocities=now), applied

    def current_velocity(self, state: DynamicsState) -> np.ndarray | None:
        """The point's velocity ``(B, N, 2)`` at the end of the last step (zero at the start);
        ``None`` for a state built without one."""
        return state.velocities


def _heading_vectors(theta: np.ndarray) -> np.ndarray:
    """``h(theta) = (cos theta, sin theta)``, ``(...) -> (..., 2)``."""
    return np.stack([np.cos(theta), np.sin(theta)], axis=-1)


def _rotate_scaled(along: np.ndarray, across: np.ndarray, theta: np.ndarray, scale) -> np.ndarray:
    """``scale (along h(theta) + across h^perp(theta))``, ``(...) -> (..., 2)``."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([scale * (along * c - across * s), scale * (along * s + across * c)], axis=-1)
