"""Single integrator: the agents move at the commanded velocity, ``p(k+1) = p(k) + dt u``.

Today's model and the simulator's default. The point is the agent; the command is the
desired velocity itself, applied without limit over the step (explicit Euler, exact for a
velocity held constant over ``dt``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from reformation.dynamics.base import DynamicsState, check_positions, register_dynamics

__all__ = ["SingleIntegrator"]


@register_dynamics("single_integrator")
@dataclass(frozen=True)
class SingleIntegrator:
    r"""``\dot p = u``: the agent moves at the velocity it is commanded; no parameters.

    ``command`` returns the desired velocity unchanged (the same object); ``integrate``
    returns ``p + dt u`` and ``u`` itself as the applied velocity, written exactly as the
    simulator's Euler step so the results are bit-identical to it.
    """

    name: ClassVar[str] = "single_integrator"
    reference: ClassVar[str] = "explicit Euler step of p' = u (docs/paper.md, eq. 2)"

    def init(self, positions: np.ndarray, headings: np.ndarray | None = None) -> DynamicsState:
        """The state at ``positions``.

        Parameters
        ----------
        positions : ndarray, shape (B, N, 2)
            m.
        headings : ignored
            A point has no heading; accepted so every model is initialised alike.

        Returns
        -------
        DynamicsState
            ``positions`` only (``headings`` and ``velocities`` are ``None``).
        """
        return DynamicsState(positions=check_positions(positions))

    def command(self, state: DynamicsState, desired_velocity: np.ndarray) -> np.ndarray:
        """The desired velocity ``(B, N, 2)`` itself (the same object)."""
        return desired_velocity

    def integrate(self, state: DynamicsState, command: np.ndarray, dt: float) -> tuple[DynamicsState, np.ndarray]:
        """``p' = p + dt u`` and the applied velocity ``u`` (``command`` itself).

        Parameters
        ----------
        state : DynamicsState
            ``positions`` ``(B, N, 2)``.
        command : ndarray, shape (B, N, 2)
            Velocity ``u``, m/s.
        dt : float
            Step, s.
        """
        return DynamicsState(positions=state.positions + dt * command), command

    def current_velocity(self, state: DynamicsState) -> None:
        """``None``: a single integrator's velocity is whatever it is commanded."""
        return None
