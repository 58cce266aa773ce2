"""A checker for avoidance laws, in the spirit of Gymnasium's ``env_checker``.

Every law registered with :func:`reformation.avoidance.register` must pass
:func:`check_law`. A law is called as the simulator calls it, ``law.push(agent_pos,
nominal_vel, perception, context)`` (:class:`reformation.avoidance.base.AvoidanceLaw`), with
``agent_pos`` and ``nominal_vel`` ``(B, N, 2)`` and ``perception`` a
:class:`reformation.core.sensing.Perception` whose ``position`` and ``velocity`` are
``(B, N, M, 2)`` and ``known`` ``(B, N, M)`` bool; it returns the push ``(B, N, 2)`` and
``None`` or an ``(B, N)`` bool mask of infeasible agents.

The checks, each raising :class:`LawCheckError` (an ``AssertionError``) that names the
law and the failed property:

1. output is a float array of shape ``(B, N, 2)``, and the inputs are not modified;
2. finite on random inputs and on degenerate ones (agent on the obstacle, zero relative
   velocity, vertical and horizontal relative velocity, exact head-on approach, receding
   obstacle on the line of motion);
3. deterministic: the same input twice gives identical output;
4. zero push when no obstacle is known, and with ``M = 0`` obstacles (for a law with
   ``agent_interaction = True``, with the agents far apart and within its ``max_speed``);
5. batch consistency: each batch element alone gives what it gives inside the batch;
6. translation invariance: shifting agents and obstacles by the same vector changes
   nothing (inputs on a dyadic grid, shifts by integers, so the relative vectors are
   exact and sign-based laws are compared without rounding ties);
7. rotation equivariance by 90 degrees, only if the law's ``rotation_equivariant``
   attribute is true (a rotation by 90 degrees is exact in floating point).
"""

from __future__ import annotations

import numpy as np

from reformation.avoidance.base import AvoidanceLaw, LawContext
from reformation.core.sensing import Perception

__all__ = ["LawCheckError", "check_law", "check_all_registered"]

# Tolerance of the comparisons between two calls that should agree up to rounding
# (batch slicing, translation): relative 1e-9, absolute 1e-12 m/s. Determinism is
# checked exactly.
_RTOL = 1e-9
_ATOL = 1e-12

_B, _N, _M = 3, 4, 3
_CONTEXT = LawContext(dt=0.05, agent_radius=0.2, detection_radius=1.0)   # the paper scenarios' values


class LawCheckError(AssertionError):
    """An avoidance law broke the interface contract."""


def _label(law) -> str:
    return repr(getattr(law, "name", None) or type(law).__name__)


def _perception(pos, vel, known) -> Perception:
    return Perception(position=pos, velocity=vel, known=known)


def _copy(inputs):
    a, v, p = inputs
    return a.copy(), v.copy(), _perception(p.position.copy(), p.velocity.copy(), p.known.copy())


def _call(law, inputs, what: str) -> np.ndarray:
    agent_pos, nominal_vel, perception = inputs
    B, N = agent_pos.shape[:2]
    before = _copy(inputs)
    if not isinstance(law, AvoidanceLaw):
        raise LawCheckError(f"law {_label(law)} must be an instance of reformation.avoidance.base.AvoidanceLaw; "
                            f"got {type(law).__name__}")
    try:
        out, infeasible = law.push(agent_pos, nominal_vel, perception, _CONTEXT)
    except Exception as exc:  # noqa: BLE001 - report any failure as a check failure
        raise LawCheckError(f"law {_label(law)} raised {type(exc).__name__}: {exc} on {what}") from exc
    for name, old, new in (("agent_pos", before[0], agent_pos), ("nominal_vel", before[1], nominal_vel),
                           ("perception.position", before[2].position, perception.position),
                           ("perception.velocity", before[2].velocity, perception.velocity),
                           ("perception.known", before[2].known, perception.known)):
        if not np.array_equal(old, new, equal_nan=True):
            raise LawCheckError(f"law {_label(law)} modified its input {name} on {what}")
    if infeasible is not None and (not isinstance(infeasible, np.ndarray) or infeasible.shape != (B, N)
                                   or infeasible.dtype != bool):
        raise LawCheckError(f"law {_label(law)} must report infeasible agents as None or a bool array of shape "
                            f"{(B, N)}; got {infeasible!r:.80} on {what}")
    if not isinstance(out, np.ndarray):
        raise LawCheckError(f"law {_label(law)} must return a numpy array; got {type(out).__name__} on {what}")
    if out.shape != (B, N, 2):
        raise LawCheckError(f"law {_label(law)} must return shape {(B, N, 2)}; got {out.shape} on {what}")
    if not np.issubdtype(out.dtype, np.floating):
        raise LawCheckError(f"law {_label(law)} must return a float array; got dtype {out.dtype} on {what}")
    if not np.all(np.isfinite(out)):
        bad = tuple(int(x) for x in np.argwhere(~np.isfinite(out))[0])
        raise LawCheckError(f"law {_label(law)} returned a non-finite push {out[bad[:2]]} at (batch, agent) "
                            f"{bad[:2]} on {what}")
    return out


def _random_inputs(rng: np.random.Generator, B: int, N: int, M: int, *, known_p: float = 0.8, grid: float | None = None):
    """Agents in [-2, 2]^2, obstacles within 1 m of their agent, speeds up to 1 m/s."""
    def draw(low, high, shape):
        x = rng.uniform(low, high, shape)
        return np.round(x / grid) * grid if grid else x

    agent_pos = draw(-2.0, 2.0, (B, N, 2))
    nominal_vel = draw(-1.0, 1.0, (B, N, 2))
    obs_pos = agent_pos[:, :, None] + draw(-1.0, 1.0, (B, N, M, 2))
    obs_vel = draw(-1.0, 1.0, (B, N, M, 2))
    known = rng.random((B, N, M)) < known_p
    return agent_pos, nominal_vel, _perception(obs_pos, obs_vel, known)


def _degenerate_inputs():
    """One batch element per case, one agent, one known obstacle: ``(name, inputs)``."""
    cases = {
        # (agent position, nominal velocity, obstacle position, obstacle velocity)
        "agent on the obstacle (P = 0), moving": ((1.0, 2.0), (0.5, 0.0), (1.0, 2.0), (0.0, 0.0)),
        "agent on the obstacle (P = 0), V = 0": ((1.0, 2.0), (0.3, 0.3), (1.0, 2.0), (0.3, 0.3)),
        "zero relative velocity (V = 0)": ((0.0, 0.0), (0.2, -0.1), (0.5, 0.1), (0.2, -0.1)),
        "everything zero": ((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)),
        "vertical relative velocity (V_x = 0)": ((0.0, 0.0), (0.0, 1.0), (0.1, 0.5), (0.0, 0.0)),
        "horizontal relative velocity (V_y = 0)": ((0.0, 0.0), (1.0, 0.0), (0.5, 0.1), (0.0, 0.0)),
        "head-on (P parallel to V)": ((0.0, 0.0), (1.0, 1.0), (0.5, 0.5), (0.0, 0.0)),
        "head-on on an axis": ((0.0, 0.0), (1.0, 0.0), (0.5, 0.0), (0.0, 0.0)),
        "receding on the line of motion": ((0.0, 0.0), (1.0, 0.0), (-0.5, 0.0), (0.0, 0.0)),
        "tiny relative velocity": ((0.0, 0.0), (1e-13, 0.0), (0.5, 0.0), (0.0, 0.0)),
        "tiny separation": ((0.0, 0.0), (1.0, 0.5), (1e-13, -1e-13), (0.0, 0.0)),
    }
    out = []
    for name, (a, v, p, w) in cases.items():
        arr = lambda x, shape: np.broadcast_to(np.asarray(x, float), shape).copy()  # noqa: E731
        inputs = (arr(a, (1, 1, 2)), arr(v, (1, 1, 2)),
                  _perception(arr(p, (1, 1, 1, 2)), arr(w, (1, 1, 1, 2)), np.ones((1, 1, 1), bool)))
        out.append((name, inputs))
    return out


def _close(a, b) -> bool:
    return np.allclose(a, b, rtol=_RTOL, atol=_ATOL)


def _rot90(x: np.ndarray) -> np.ndarray:
    """Rotate vectors (last axis) by +90 degrees: (x, y) -> (-y, x), exact in floating point."""
    return np.stack([-x[..., 1], x[..., 0]], axis=-1)


def check_law(law, *, seed: int = 0) -> None:
    """Check that ``law`` honours the avoidance-law contract; raise :class:`LawCheckError` if not."""
    rng = np.random.default_rng(seed)
    name = _label(law)

    # 1-2. shape, dtype, finiteness on random input
    rand = _random_inputs(rng, _B, _N, _M)
    out = _call(law, rand, "random input")

    # 2. degenerate inputs, one at a time and all together in one batch
    degenerate = _degenerate_inputs()
    for case, inputs in degenerate:
        _call(law, inputs, f"degenerate input: {case}")
    stacked = tuple(np.concatenate([inp[k] for _, inp in degenerate]) for k in range(2))
    stacked_perc = _perception(*(np.concatenate([getattr(inp[2], f) for _, inp in degenerate])
                                 for f in ("position", "velocity", "known")))
    _call(law, (*stacked, stacked_perc), "all degenerate inputs in one batch")

    # 3. determinism
    again = _call(law, _copy(rand), "random input (second call)")
    if not np.array_equal(out, again):
        raise LawCheckError(f"law {name} is not deterministic: two calls on the same input differ by up to "
                            f"{np.max(np.abs(out - again)):g}")

    # 4. nothing known, no obstacles. A law that also avoids other agents (class attribute
    # ``agent_interaction``, e.g. ORCA) is checked with the agents 10 km apart, where no
    # agent constrains another, and nominal speeds within its speed limit.
    a, v, p = rand
    a0, v0 = a, v
    if law.agent_interaction:
        a0 = a + 1e4 * np.arange(a.shape[1])[None, :, None]
        limit = getattr(law, "max_speed", np.inf)          # and within its speed limit
        speed = np.linalg.norm(v, axis=-1, keepdims=True)
        v0 = v * np.minimum(1.0, 0.5 * limit / np.maximum(speed, 1e-300))
    unknown = (a0, v0, _perception(p.position, p.velocity, np.zeros_like(p.known)))
    out0 = _call(law, unknown, "input with no obstacle known")
    if np.any(out0 != 0):
        raise LawCheckError(f"law {name} pushes when no obstacle is known (known all false): max |u| = "
                            f"{np.max(np.abs(out0)):g}")
    empty = (a0, v0, _perception(np.zeros((_B, _N, 0, 2)), np.zeros((_B, _N, 0, 2)), np.zeros((_B, _N, 0), bool)))
    out_empty = _call(law, empty, "input with M = 0 obstacles")
    if np.any(out_empty != 0):
        raise LawCheckError(f"law {name} pushes with M = 0 obstacles: max |u| = {np.max(np.abs(out_empty)):g}")

    # 5. batch consistency
    for b in range(_B):
        single = (a[b : b + 1], v[b : b + 1],
                  _perception(p.position[b : b + 1], p.velocity[b : b + 1], p.known[b : b + 1]))
        got = _call(law, single, f"batch element {b} alone")
        if not _close(got, out[b : b + 1]):
            raise LawCheckError(f"law {name} is not batch-consistent: batch element {b} alone gives {got[0].tolist()}, "
                                f"inside the batch {out[b].tolist()}")

    # 6. translation invariance on a dyadic grid (exact relative vectors)
    grid = _random_inputs(rng, _B, _N, _M, grid=1.0 / 16)
    base = _call(law, grid, "dyadic-grid input")
    ga, gv, gp = grid
    for shift in ((3.0, -5.0), (-128.0, 64.0)):
        c = np.asarray(shift)
        moved = (ga + c, gv, _perception(gp.position + c, gp.velocity, gp.known))
        got = _call(law, moved, f"input shifted by {shift}")
        if not _close(got, base):
            raise LawCheckError(f"law {name} is not translation-invariant: shifting agents and obstacles by "
                                f"{shift} changes the push by up to {np.max(np.abs(got - base)):g}")

    # 7. rotation equivariance by 90 degrees, if claimed
    if law.rotation_equivariant:
        turned = (_rot90(a), _rot90(v), _perception(_rot90(p.position), _rot90(p.velocity), p.known))
        got = _call(law, turned, "input rotated by 90 degrees")
        if not _close(got, _rot90(out)):
            raise LawCheckError(f"law {name} claims rotation_equivariant but rotating the input by 90 degrees does "
                                f"not rotate the push: differs by up to {np.max(np.abs(got - _rot90(out))):g}")


def check_all_registered(*, seed: int = 0) -> list[str]:
    """Run :func:`check_law` on every registered law built with its defaults; return the names."""
    from reformation.avoidance import law_names, make_law

    names = law_names()
    for law_name in names:
        check_law(make_law(law_name), seed=seed)
    return names
