"""What every robot model is: :class:`Dynamics`, what it carries: :class:`DynamicsState`.

A model is a frozen dataclass whose fields are its parameters, registered by name with
:func:`register_dynamics` and built from a parameter table with :func:`make_dynamics`. The
simulator drives one point per agent, the *controlled point*: the formation law, sensing
and metrics see its position, and the controller asks for its planar velocity. A step is

``state = model.init(positions, headings)`` once, then per step
``cmd = model.command(state, desired_velocity)`` and
``state, applied_velocity = model.integrate(state, cmd, dt)``.

==================  ==============  ==========================================================
array               shape           meaning
==================  ==============  ==========================================================
positions           (B, N, 2)       the controlled points, m
headings            (B, N)          heading theta, rad in (-pi, pi] (unicycle only)
velocities          (B, N, 2)       velocity, m/s (double integrator: the state; unicycle: the point's, end of step)
desired_velocity    (B, N, 2)       the velocity the controller asks of the point, m/s
command             (B, N, 2)       the model's input: a velocity (single integrator),
                                    (v, omega) (unicycle), an acceleration (double integrator)
applied_velocity    (B, N, 2)       displacement of the point over the step / dt, m/s
==================  ==============  ==========================================================

Every array carries the leading batch axis ``B`` (episodes) and the agent axis ``N``; no
model loops over agents or episodes in Python.

Parameters are validated by the rules declared in each field's metadata
(:mod:`reformation.config.validation`): ``make_dynamics("unicycle", max_speed=-1)`` raises
``InputError: agents.max_speed must be > 0; got -1``. For a model built directly in Python,
``reformation.config.validation.check(model, "agents")`` runs the same rules.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from reformation.config.registry import DYNAMICS
from reformation.config.validation import InputError, build, check_finite_array, one_of

__all__ = ["DynamicsState", "Dynamics", "register_dynamics", "dynamics_names", "dynamics_class",
           "make_dynamics", "check_step", "wrap_angle", "saturate_norm", "initial_headings"]


@dataclass(frozen=True)
class DynamicsState:
    """The state of ``B`` episodes of ``N`` agents.

    Parameters
    ----------
    positions : ndarray, shape (B, N, 2)
        The controlled points, m: what the formation law, sensing and metrics see.
    headings : ndarray, shape (B, N), optional
        Headings theta in (-pi, pi], rad; unicycle only, else ``None``.
    velocities : ndarray, shape (B, N, 2), optional
        Velocity of the controlled point, m/s: the double integrator's state velocity, the
        unicycle's point velocity at the end of the last step; ``None`` for the single integrator.
    """

    positions: np.ndarray
    headings: np.ndarray | None = None
    velocities: np.ndarray | None = None


@runtime_checkable
class Dynamics(Protocol):
    """A robot model (see the module docstring for the step)."""

    name: str

    def init(self, positions: np.ndarray, headings: np.ndarray | None = None) -> DynamicsState:
        """The state at rest at ``positions`` ``(B, N, 2)``, headings ``(N,)`` or ``(B, N)`` (default 0 rad)."""
        ...

    def command(self, state: DynamicsState, desired_velocity: np.ndarray) -> np.ndarray:
        """The model's input ``(B, N, 2)`` for the desired velocity ``(B, N, 2)`` of the point."""
        ...

    def integrate(self, state: DynamicsState, command: np.ndarray, dt: float) -> tuple[DynamicsState, np.ndarray]:
        """The state after ``dt`` under ``command`` and the applied velocity ``(B, N, 2)``."""
        ...

    def current_velocity(self, state: DynamicsState) -> np.ndarray | None:
        """The point's velocity now ``(B, N, 2)`` where the state has one, else ``None``."""
        ...


# --- helpers -------------------------------------------------------------------------


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to ``(-pi, pi]``: ``+pi`` is kept and ``-pi`` maps to ``+pi``.

    Angles already in ``(-pi, pi]`` are returned unchanged (bit for bit); the others become
    ``pi - mod(pi - a, 2 pi)``, with the one rounding case fixed where ``np.mod`` of a tiny
    negative number returns ``2 pi`` itself (``np.mod(-1e-20, 2 pi) == 2 pi``), which would
    give ``-pi``. (``np.arctan2(sin a, cos a)``, as Robotarium wraps, gives ``[-pi, pi]``.)

    Parameters
    ----------
    angle : ndarray, any shape
        rad.

    Returns
    -------
    ndarray, same shape
        In ``(-pi, pi]``.

    Examples
    --------
    >>> wrap_angle(np.array([-np.pi, np.pi, 3 * np.pi, 0.5]))
    array([3.14159265, 3.14159265, 3.14159265, 0.5       ])
    """
    angle = np.asarray(angle, dtype=float)
    out = np.pi - np.mod(np.pi - angle, 2 * np.pi)
    out = np.where(out <= -np.pi, out + 2 * np.pi, out)
    return np.where((angle > -np.pi) & (angle <= np.pi), angle, out)


def saturate_norm(x: np.ndarray, limit: float | None) -> np.ndarray:
    """``x`` ``(..., 2)`` scaled down to norm ``limit`` where longer, direction kept: ``sat(x, m) = x min(1, m / |x|)``.

    ``limit=None``: ``x`` unchanged. The norm is ``np.hypot`` (no overflow for large ``x``);
    zero vectors stay zero.
    """
    if limit is None:
        return x
    norm = np.hypot(x[..., 0], x[..., 1])
    over = norm > limit
    scale = np.where(over, limit / np.where(over, norm, 1.0), 1.0)
    return x * scale[..., None]


def initial_headings(positions: np.ndarray, headings) -> np.ndarray:
    """Headings ``(B, N)`` wrapped to ``(-pi, pi]`` from ``None`` (all 0 rad), ``(N,)`` or ``(B, N)``."""
    b, n = positions.shape[:2]
    if headings is None:
        return np.zeros((b, n))
    arr = check_finite_array("headings", headings)
    if arr.shape not in ((n,), (b, n)):
        raise InputError(f"headings must have shape ({n},) or ({b}, {n}); got shape {arr.shape}")
    return wrap_angle(np.broadcast_to(arr, (b, n)))


def check_positions(positions) -> np.ndarray:
    """``positions`` as a finite float array of shape ``(B, N, 2)`` (no copy if it already is one)."""
    return check_finite_array("positions", positions, shape=(None, None, 2))


# --- registry ------------------------------------------------------------------------

def register_dynamics(name: str):
    """Class decorator: register a model under ``name`` (and set its ``name`` attribute) in
    :data:`reformation.config.registry.DYNAMICS`, where ``agents.dynamics`` is looked up."""
    return DYNAMICS.register(name)


def unregister_dynamics(name: str) -> None:
    """Remove the model registered as ``name`` (not a built-in)."""
    DYNAMICS.unregister(name)


def dynamics_names() -> list[str]:
    """The registered model names, sorted."""
    return sorted(DYNAMICS.names())


def dynamics_class(name: str, *, path: str = "agents") -> type:
    """The class registered as ``name``; ``InputError`` with a did-you-mean suggestion otherwise."""
    DYNAMICS.check_name(name, f"{path}.dynamics")
    return DYNAMICS.get(name)


def make_dynamics(name: str, /, *, path: str = "agents", **params) -> Dynamics:
    """Build model ``name`` from its parameters, each validated by its field rule.

    Parameters
    ----------
    name : str
        A registered model: ``single_integrator`` (today's model, the default of the
        simulator), ``unicycle``, ``double_integrator`` (:func:`dynamics_names`).
    path : str
        Where the parameters live, for the messages (``agents.max_speed must be > 0; got -1``).
    **params
        The model's fields. ``preset="gritsbot"`` (unicycle) starts from a named set of
        parameters (:data:`reformation.dynamics.unicycle.GRITSBOT`); the parameters given
        alongside it override the preset's.

    Raises
    ------
    InputError
        Unknown name (with a suggestion), unknown parameter, unknown preset, or a value that
        breaks its field's rule: one line naming the field, the constraint and the value.

    Examples
    --------
    >>> make_dynamics("unicycle", preset="gritsbot")
    Unicycle(projection_distance=0.05, max_speed=0.2, max_turn_rate=3.6363636363636362)
    """
    cls = dynamics_class(name, path=path)
    context = f" for dynamics '{name}'"
    if "preset" in params:
        preset = params.pop("preset")
        presets = getattr(cls, "presets", {})
        if not presets:
            raise InputError(f"unknown key '{path}.preset'{context} (it has no presets); got {preset!r}")
        params = {**presets[one_of(*presets)(f"{path}.preset", preset)], **params}
    return build(cls, params, path, context=context)


def check_step(dynamics, dt: float, *, path: str = "agents", dt_field: str = "simulation.dt") -> None:
    """Raise ``InputError`` if ``dynamics`` cannot take a stable step of ``dt``; call once per run.

    Only the double integrator has such a constraint (``velocity_gain * dt < 2``, see
    :class:`reformation.dynamics.double_integrator.DoubleIntegrator`); for the other models
    this does nothing. ``dt`` itself is ``simulation.dt``, validated with the scenario. A model declares its constraint as a method
    ``check_step(dt, *, path, dt_field)``.
    """
    hook = getattr(dynamics, "check_step", None)
    if hook is not None:
        hook(dt, path=path, dt_field=dt_field)
