"""``saturated_integrator``: a single integrator whose speed is capped in norm.

    v = u * min(1, max_speed / |u|),    p' = p + dt v

``u`` is the desired velocity ``(B, N, 2)``; the direction is kept, only the length is cut.
Where no agent asks for more than ``max_speed`` the step is, bit for bit, the single
integrator's (``p + dt u``). ``max_speed`` is read from ``[agents].max_speed``, the field of
the same name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from reformation.config.validation import InputError, check_finite_array, number, optional
from reformation.dynamics import DynamicsState

__all__ = ["SaturatedIntegrator"]


@dataclass(frozen=True)
class SaturatedIntegrator:
    """``p' = p + dt sat(u, max_speed)`` (module docstring).

    Parameters
    ----------
    max_speed : float
        ``|v|`` limit, m/s, > 0. It must be given: ``None`` (``[agents].max_speed`` absent)
        is refused by :meth:`check_step`, which the simulator calls once per run.
    """

    # ``name`` is set by the registry too, but declaring it makes an instance a
    # ``reformation.dynamics.Dynamics`` (a runtime-checked Protocol) before registration as well
    name: ClassVar[str] = "saturated_integrator"
    reference: ClassVar[str] = "docs/extending.md, worked example 3"

    max_speed: float | None = field(default=None, metadata={"rule": optional(number(gt=0))})

    def init(self, positions, headings=None):
        """At ``positions`` ``(B, N, 2)``, m; ``headings`` ignored (a point has none)."""
        return DynamicsState(positions=check_finite_array("positions", positions, shape=(None, None, 2)))

    def command(self, state, desired_velocity):
        """The desired velocity ``(B, N, 2)`` scaled down to norm ``max_speed`` where longer."""
        u = np.asarray(desired_velocity, dtype=float)
        speed = np.hypot(u[..., 0], u[..., 1])                                   # (B, N)
        over = speed > self.max_speed
        scale = self.max_speed / np.where(over, speed, 1.0)
        return np.where(over[..., None], u * scale[..., None], u)               # u itself where not over

    def integrate(self, state, command, dt):
        """``p' = p + dt v`` with ``v = command`` (already capped), and ``v`` as the applied velocity."""
        return DynamicsState(positions=state.positions + dt * command), command

    def current_velocity(self, state):
        """``None``: as for the single integrator, the velocity is the (capped) command."""
        return None

    def check_step(self, dt, *, path="agents", dt_field="simulation.dt"):
        """``InputError`` unless ``max_speed`` is given (called once per run by the simulator)."""
        if self.max_speed is None:
            raise InputError(f"{path}.max_speed must be given for dynamics 'saturated_integrator'; got none")
