"""Robot dynamics behind one seam: how a commanded planar velocity moves an agent.

================================  ============================================================
model                             state, command
================================  ============================================================
``single_integrator`` (default)   ``p``; command = the velocity: ``p' = p + dt u``
``unicycle``                      ``p``, ``theta``; command ``(v, omega)`` through Robotarium's
                                  near-identity diffeomorphism, exact arc step
``double_integrator``             ``p``, ``v``; command = ``sat(k (u - v), a_max)``,
                                  semi-implicit Euler
================================  ============================================================

Per run: ``model = make_dynamics(name, **params)``, ``check_step(model, dt)``,
``state = model.init(positions, headings)``; per step:
``state, applied = model.integrate(state, model.command(state, u), dt)`` with ``u`` the
desired velocity ``(B, N, 2)`` of each agent's controlled point (see :mod:`.base` for the
shapes). ``make_dynamics("unicycle", preset="gritsbot")`` is Robotarium's GRITSbot.

This layer sits above ``reformation.core`` and imports only NumPy, SciPy, ``core`` and
``config.validation``.
"""

from __future__ import annotations

from reformation.dynamics.base import (
    Dynamics, DynamicsState, check_step, dynamics_class, dynamics_names, make_dynamics, register_dynamics,
    saturate_norm, unregister_dynamics, wrap_angle,
)
from reformation.dynamics.double_integrator import DoubleIntegrator
from reformation.dynamics.single_integrator import SingleIntegrator
from reformation.dynamics.unicycle import GRITSBOT, Unicycle

__all__ = ["Dynamics", "DynamicsState", "make_dynamics", "register_dynamics", "unregister_dynamics", "dynamics_names", "dynamics_class",
           "check_step", "wrap_angle", "saturate_norm", "SingleIntegrator", "Unicycle", "DoubleIntegrator", "GRITSBOT"]
