"""The compiled engine's sign law, one agent-obstacle pair at a time
(:func:`reformation.sim._kernel.sign_push`, which the scalar and lane kernels inline), against
the NumPy engine's :func:`reformation.avoidance.sign_laws.sign_push`: the same push to the bit
on every input, exact zeros included. Where a component of the relative velocity or of the
obstacle's place is exactly zero, eq. (8)'s axis factors meet the paper's tie break
``sgn(0) = +1``; whole runs almost never give an exact zero, so the runs' equivalence tests
(``tests/sim/test_compiled.py``) do not reach it."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from reformation.avoidance.sign_laws import sign_push as numpy_push
from reformation.sim._kernel import sign_push as kernel_push

# exact zeros of both signs and a few round values, beside arbitrary ones
component = st.one_of(st.sampled_from([0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 0.3, -0.3]),
                      st.floats(-10, 10, allow_nan=False))
positive = st.one_of(st.sampled_from([0.5, 0.8, 1.0]), st.floats(1e-3, 10))


def _both(Px, Py, Vx, Vy, gain, prot, q, approach_gate, avoiding, axis_factor):
    ours = kernel_push(Px, Py, Vx, Vy, gain, prot, q, approach_gate, avoiding, axis_factor)
    ref = numpy_push(np.array([[Px, Py]]), np.array([[Vx, Vy]]), np.array([True]), gain=gain,
                     protection_radius=prot, min_axis_distance=q, approach_gate=approach_gate,
                     cross_sign="avoiding" if avoiding else "textbook", axis_factor=axis_factor)[0]
    return np.array(ours), ref


@given(component, component, component, component, positive, positive, positive, st.booleans(), st.booleans(),
       st.booleans())
def test_the_compiled_push_is_numpys_to_the_bit(Px, Py, Vx, Vy, gain, prot, q, approach_gate, avoiding,
                                                 axis_factor):
    ours, ref = _both(Px, Py, Vx, Vy, gain, prot, q, approach_gate, avoiding, axis_factor)
    assert np.array_equal(ours, ref), (ours, ref)


def test_a_zero_velocity_component_meets_the_tie_break_by_hand():
    """The obstacle at P = (0.5, 0.2) from the agent, the relative velocity V = (-0.4, 0) (no y
    component, the pair receding):
    eq. (8) as printed gives H = sgn(Px Vx Vy) = sgn(-0.0) = +1 and J = sgn(Py Vy Vx) = +1;
    s = sgn(Vx Py - Vy Px) = sgn(-0.08) = -1. d_m = |Px Vy - Py Vx| / |V| = 0.08 / 0.4 = 0.2 <= r,
    and P . V = -0.2 < 0: gated out with the approach gate, pushed without it:
    (eta s H / max(|Px|, q), -eta s J / max(|Py|, q)) = (0.5 (-1) / 0.5, -0.5 (-1) / 0.5) = (-1, 1)."""
    args = dict(gain=0.5, prot=0.8, q=0.5, avoiding=True, axis_factor=True)
    ours, ref = _both(0.5, 0.2, -0.4, 0.0, approach_gate=False, **args)
    assert np.array_equal(ours, [-1.0, 1.0]) and np.array_equal(ref, [-1.0, 1.0])
    ours, ref = _both(0.5, 0.2, -0.4, 0.0, approach_gate=True, **args)
    assert np.array_equal(ours, [0.0, 0.0]) and np.array_equal(ref, [0.0, 0.0])
