"""The sign-based avoidance laws (avoidance/sign_laws.py), against hand-computed pushes.

Defaults of both laws (and of the paper): eta = 0.5, r = 0.8, q = 0.5.
Notation (docs/paper.md): P = p_o - p_i, V = v_i - v_o; s = sgn(V_x P_y - V_y P_x) ("avoiding");
paper H = sgn(P_x V_x V_y), J = sgn(P_y V_y V_x); corrected H = sgn(V_y), J = sgn(V_x);
L = (s H, -s J); u_l = eta L_l / max(|P_l|, q); sgn(0) = +1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from degenerate import PV_CASES, pv_arrays
from reformation.avoidance import law_names, make_law
from reformation.avoidance.sign_laws import CorrectedLaw, NoAvoidance, PaperLaw, miss_distance, sgn0, sign_push
from reformation.core.sensing import Perception

DEFAULTS = dict(gain=0.5, protection_radius=0.8, min_axis_distance=0.5)


def push(P, V, *, law="paper", known=True, approach_gate=True, cross_sign="avoiding", **kw):
    params = {**DEFAULTS, **kw}
    return sign_push(np.asarray(P, float), np.asarray(V, float), np.asarray(known),
                     approach_gate=approach_gate, cross_sign=cross_sign,
                     axis_factor=(law == "paper"), **params)


def test_registry_has_the_three_laws():
    assert set(law_names()) >= {"paper", "corrected", "none"}
    assert isinstance(make_law("paper"), PaperLaw)
    assert isinstance(make_law("corrected"), CorrectedLaw)
    assert isinstance(make_law("none"), NoAvoidance)
    assert make_law("paper") == PaperLaw(**DEFAULTS)  # the defaults are the paper's values


@pytest.mark.parametrize(("x", "expected"), [(0.0, 1.0), (-0.0, 1.0), (2.5, 1.0), (-1e-300, -1.0), (5e-324, 1.0)])
def test_sgn0(x, expected):
    assert sgn0(np.float64(x)) == expected


@pytest.mark.parametrize(("P", "V", "d"), [
    ((1.0, 0.2), (1.0, 0.0), 0.2),                              # |1*0 - 0.2*1| / 1
    ((1.0, -0.3), (1.0, 0.5), 0.8 / math.sqrt(1.25)),           # |1*0.5 + 0.3*1| / sqrt(1.25)
    ((0.1, 1.0), (0.0, 1.0), 0.1),                              # V vertical: |0.1*1 - 0| / 1
    ((0.5, 0.5), (1.0, 1.0), 0.0),                              # head-on
    ((3.0, 4.0), (0.0, -2.0), 3.0),                             # |3*(-2) - 0| / 2
])
def test_miss_distance_hand(P, V, d):
    assert miss_distance(np.array(P), np.array(V)) == pytest.approx(d, rel=1e-15, abs=1e-15)


@pytest.mark.parametrize("V", [(0.0, 0.0), (1e-13, 0.0), (-0.0, 0.0)])
def test_miss_distance_no_threat_without_relative_motion(V):
    assert miss_distance(np.array([0.3, 0.2]), np.array(V)) == math.inf
    # and no push: d_m = inf > r
    np.testing.assert_array_equal(push((0.3, 0.2), V), [0.0, 0.0])
    np.testing.assert_array_equal(push((0.3, 0.2), V, approach_gate=False), [0.0, 0.0])


small = st.floats(-100, 100, allow_nan=False)


@settings(max_examples=200)
@given(small, small, small, st.one_of(st.floats(1e-3, 100), st.floats(-100, -1e-3)))
def test_miss_distance_equals_slope_form_of_eq5(Px, Py, Vy, Vx):
    # Eq. (5) with K = V_y / V_x, x_i - x_o = -P_x, y_o - y_i = P_y:
    # d_m = |K x_i - y_i + y_o - K x_o| / sqrt(K^2 + 1) = |P_y - K P_x| / sqrt(K^2 + 1).
    # Both forms round at ~1e-16 relative to |P| <= 141 (|K| <= 1e5 costs ~K eps |P| / K): 1e-9 abs.
    K = Vy / Vx
    slope = abs(K * (-Px) + Py) / math.sqrt(K * K + 1)
    assert miss_distance(np.array([Px, Py]), np.array([Vx, Vy])) == pytest.approx(slope, rel=1e-9, abs=1e-9)


# --- hand-computed pushes ------------------------------------------------------------------

HAND = [
    # id, P, V, paper push, corrected push
    # P=(1, 0.2), V=(1, 0): s = sgn(1*0.2 - 0*1) = +1; paper H = sgn(1*1*0) = sgn(0) = +1,
    # J = sgn(0.2*0*1) = +1; corrected H = sgn(0) = +1, J = sgn(1) = +1 -> L = (1, -1);
    # d_m = 0.2 <= 0.8, P.V = 1 > 0; denominators (max(1, .5), max(.2, .5)) = (1, .5):
    # u = 0.5 * (1/1, -1/0.5) = (0.5, -1.0) for both.
    ("A", (1.0, 0.2), (1.0, 0.0), (0.5, -1.0), (0.5, -1.0)),
    # P=(1, -0.3), V=(1, 0.5): s = sgn(1*(-0.3) - 0.5*1) = sgn(-0.8) = -1;
    # paper H = sgn(1*1*0.5) = +1, J = sgn(-0.3*0.5*1) = -1 -> L = (-1, -1);
    # corrected H = sgn(0.5) = +1, J = sgn(1) = +1 -> L = (-1, +1);
    # d_m = 0.8/sqrt(1.25) = 0.7155 <= 0.8, P.V = 0.85 > 0; denominators (1, 0.5):
    # paper (-0.5, -1.0), corrected (-0.5, +1.0).
    ("B", (1.0, -0.3), (1.0, 0.5), (-0.5, -1.0), (-0.5, 1.0)),
    # V vertical: P=(0.1, 1), V=(0, 1): s = sgn(0*1 - 1*0.1) = -1; paper H = sgn(0.1*0*1) = +1,
    # J = sgn(1*1*0) = +1; corrected H = sgn(1) = +1, J = sgn(0) = +1 -> L = (-1, 1);
    # d_m = 0.1, P.V = 1; denominators (max(.1, .5), max(1, .5)) = (0.5, 1): u = (-1.0, 0.5).
    ("Vx=0", (0.1, 1.0), (0.0, 1.0), (-1.0, 0.5), (-1.0, 0.5)),
    # head-on: P=(0.5, 0.5), V=(1, 1): cross = 1*0.5 - 1*0.5 = 0 -> s = sgn(0) = +1;
    # H = sgn(0.5*1*1) = +1, J = +1 (corrected: sgn(1) = +1) -> L = (1, -1);
    # d_m = 0 <= 0.8, P.V = 1 > 0; denominators (0.5, 0.5): u = (1.0, -1.0), not zero.
    ("head-on", (0.5, 0.5), (1.0, 1.0), (1.0, -1.0), (1.0, -1.0)),
    # q-clipping: P=(0.2, 0.1), V=(1, 0): s = +1, L = (1, -1) (as A); |P_l| < q on both axes:
    # u = eta L / q = 0.5 * (1, -1) / 0.5 = (1.0, -1.0).
    ("clip both", (0.2, 0.1), (1.0, 0.0), (1.0, -1.0), (1.0, -1.0)),
    # clipping goes one way: P=(0.9, 0.1): |P_x| = 0.9 > q keeps eta/|P_x| = 0.5/0.9,
    # |P_y| = 0.1 < q gives eta/q = 1. (The swapped display after eq. (9) would give 1 and 5.)
    ("clip one way", (0.9, 0.1), (1.0, 0.0), (0.5 / 0.9, -1.0), (0.5 / 0.9, -1.0)),
    # outside the protection radius: P=(1, 0.9), V=(1, 0): d_m = 0.9 > 0.8 -> 0.
    ("d_m > r", (1.0, 0.9), (1.0, 0.0), (0.0, 0.0), (0.0, 0.0)),
    # receding behind the agent: P=(-0.5, 0), V=(1, 0): d_m = 0 but P.V = -0.5 < 0 -> gated off.
    ("receding", (-0.5, 0.0), (1.0, 0.0), (0.0, 0.0), (0.0, 0.0)),
]


@pytest.mark.parametrize(("case", "P", "V", "paper", "corrected"), HAND, ids=[h[0] for h in HAND])
@pytest.mark.parametrize("law", ["paper", "corrected"])
def test_hand_computed_push(law, case, P, V, paper, corrected):
    expected = paper if law == "paper" else corrected
    np.testing.assert_allclose(push(P, V, law=law), expected, rtol=1e-15, atol=0)


@pytest.mark.parametrize("law", ["paper", "corrected"])
def test_textbook_cross_sign_gives_opposite_push(law):
    # Case B: textbook s = sgn(P_x V_y - P_y V_x) = sgn(0.5 + 0.3) = +1, the opposite of the
    # avoiding s = -1; L and so u flip: paper (0.5, 1.0), corrected (0.5, -1.0).
    u = push((1.0, -0.3), (1.0, 0.5), law=law, cross_sign="textbook")
    np.testing.assert_allclose(u, (0.5, 1.0) if law == "paper" else (0.5, -1.0), rtol=1e-15, atol=0)
    np.testing.assert_array_equal(u, -push((1.0, -0.3), (1.0, 0.5), law=law))


@pytest.mark.parametrize("law", ["paper", "corrected"])
def test_lemma1_false_receding_obstacle_pushes_without_gate(law):
    # P=(-0.5, 0), V=(1, 0): d_m = 0 <= r, so the literal paper acts although the obstacle is
    # behind and receding (P.V = -0.5 < 0). cross = 1*0 - 0*(-0.5) = 0 -> s = +1; paper
    # H = sgn(-0.5*1*0) = sgn(-0) = +1, J = sgn(0) = +1; corrected H = sgn(0) = +1, J = sgn(1) = +1;
    # L = (1, -1), denominators (0.5, 0.5): u = (1, -1). With the gate: 0.
    P, V = (-0.5, 0.0), (1.0, 0.0)
    assert miss_distance(np.array(P), np.array(V)) == 0.0
    np.testing.assert_array_equal(push(P, V, law=law, approach_gate=True), [0.0, 0.0])
    np.testing.assert_array_equal(push(P, V, law=law, approach_gate=False), [1.0, -1.0])


@pytest.mark.parametrize(("Py", "gated"), [(0.75, True), (0.75 + 2.0**-10, False)])
def test_protection_radius_boundary_inclusive(Py, gated):
    # r = 0.75, P = (1, Py), V = (1, 0): d_m = Py exactly (dyadic); d_m <= r pushes.
    u = push((1.0, Py), (1.0, 0.0), protection_radius=0.75)
    assert bool(np.any(u != 0)) is gated


@pytest.mark.parametrize("law", ["paper", "corrected"])
def test_unknown_obstacle_gives_no_push(law):
    np.testing.assert_array_equal(push((1.0, 0.2), (1.0, 0.0), law=law, known=False), [0.0, 0.0])


@pytest.mark.parametrize("gain", [0.25, 2.0])
def test_push_is_linear_in_gain(gain):
    # u = eta L / max(|P|, q): case A with eta = gain -> gain * (1, -2).
    np.testing.assert_allclose(push((1.0, 0.2), (1.0, 0.0), gain=gain), [gain, -2.0 * gain], rtol=1e-15, atol=0)


def _perception(P_list, vel_list, known):
    pos = np.array(P_list, float)[None, None]          # agent at the origin: positions = P
    vel = np.array(vel_list, float)[None, None]
    return Perception(position=pos, velocity=vel, known=np.array(known)[None, None])


@pytest.mark.parametrize(("known", "paper", "corrected"), [
    # Agent at the origin with nominal velocity (1, 0). Obstacle 1 at (1, 0.2), at rest: V = (1, 0),
    # case A. Obstacle 2 at (1, -0.3) moving (0, -0.5): V = (1, 0) - (0, -0.5) = (1, 0.5), case B.
    # Both: paper (0.5, -1) + (-0.5, -1) = (0, -2); corrected (0.5, -1) + (-0.5, 1) = (0, 0).
    ((True, True), (0.0, -2.0), (0.0, 0.0)),
    ((True, False), (0.5, -1.0), (0.5, -1.0)),
    ((False, True), (-0.5, -1.0), (-0.5, 1.0)),
    ((False, False), (0.0, 0.0), (0.0, 0.0)),
])
def test_law_sums_pushes_over_obstacles(known, paper, corrected):
    perception = _perception([(1.0, 0.2), (1.0, -0.3)], [(0.0, 0.0), (0.0, -0.5)], list(known))
    agent = np.zeros((1, 1, 2))
    nominal = np.array([[[1.0, 0.0]]])
    np.testing.assert_allclose(PaperLaw()(agent, nominal, perception), [[paper]], rtol=1e-15, atol=0)
    np.testing.assert_allclose(CorrectedLaw()(agent, nominal, perception), [[corrected]], rtol=1e-15, atol=0)
    np.testing.assert_array_equal(NoAvoidance()(agent, nominal, perception), np.zeros((1, 1, 2)))


def test_law_uses_relative_position_and_velocity():
    # Case A placed at agent (2, 3) with nominal (1.5, 0.5) and obstacle velocity (0.5, 0.5):
    # P = (3, 3.2) - (2, 3) = (1, 0.2), V = (1.5, 0.5) - (0.5, 0.5) = (1, 0) -> (0.5, -1.0).
    perception = Perception(position=np.array([[[[3.0, 3.2]]]]), velocity=np.array([[[[0.5, 0.5]]]]),
                            known=np.array([[[True]]]))
    u = PaperLaw()(np.array([[[2.0, 3.0]]]), np.array([[[1.5, 0.5]]]), perception)
    np.testing.assert_allclose(u, [[[0.5, -1.0]]], rtol=1e-14, atol=1e-14)


# --- Theorem 1 -----------------------------------------------------------------------------


def _dm_rate(P, V, u):
    """d/d delta of d_m(P, V + delta u) at 0: d_m = |c| / |V|, c = P_x V_y - P_y V_x."""
    c = P[0] * V[1] - P[1] * V[0]
    dc = P[0] * u[1] - P[1] * u[0]
    nv = math.hypot(*V)
    return math.copysign(1.0, c) * dc / nv - abs(c) * (V[0] * u[0] + V[1] * u[1]) / nv**3


def test_theorem1_false_for_paper_law_case_B():
    # Case B, paper push u = (-0.5, -1): c = 1*0.5 + 0.3*1 = 0.8, dc = 1*(-1) + 0.3*(-0.5) = -1.15,
    # V.u = -0.5 - 0.5 = -1, |V| = sqrt(1.25):
    # rate = -1.15/1.118 + 0.8 * 1 / 1.3975 = -1.0286 + 0.5724 = -0.456 < 0: d_m decreases.
    P, V = (1.0, -0.3), (1.0, 0.5)
    assert _dm_rate(P, V, push(P, V, law="paper")) == pytest.approx(-1.15 / math.sqrt(1.25) + 0.8 / 1.25**1.5)
    assert _dm_rate(P, V, push(P, V, law="paper")) < 0
    assert _dm_rate(P, V, push(P, V, law="corrected")) > 0


@settings(max_examples=300)
@given(st.floats(0.0, 2 * math.pi), st.floats(0.05, 1.0), st.floats(0.05, 1.0),
       st.floats(1e-3, 0.79), st.booleans())
def test_corrected_law_increases_miss_distance(heading, speed, ahead, miss, left):
    # docs/paper.md: dropping sgn(P_l V_l) gives a push that increases d_m in every gated configuration.
    # Approaching configurations built directly (no filtering): the obstacle lies `ahead` along
    # V and `miss` to one side, so P.V > 0 and d_m = miss in (0, r). (At closest approach,
    # P.V = 0, or exactly head-on, the first-order rate is 0, so both are left out.)
    Vx, Vy = speed * math.cos(heading), speed * math.sin(heading)
    nx, ny = -math.sin(heading), math.cos(heading)
    side = 1.0 if left else -1.0
    P = (ahead * math.cos(heading) + side * miss * nx, ahead * math.sin(heading) + side * miss * ny)
    V = (Vx, Vy)
    u = push(P, V, law="corrected")
    assert np.any(u != 0)
    assert _dm_rate(P, V, u) > 0


# --- no NaN / inf ----------------------------------------------------------------------------

finite = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=300)
@given(st.tuples(finite, finite), st.tuples(finite, finite), st.booleans(), st.sampled_from(["paper", "corrected"]),
       st.sampled_from(["avoiding", "textbook"]))
def test_push_finite_for_any_finite_input(P, V, gate, law, cross_sign):
    with np.errstate(all="ignore"):   # overflow of products of huge inputs is allowed, NaN out is not
        u = push(P, V, law=law, approach_gate=gate, cross_sign=cross_sign)
    assert u.shape == (2,)
    assert np.all(np.isfinite(u))
    assert np.all(np.abs(u) <= 0.5 / 0.5)   # |u_l| <= eta / q = 1


@pytest.mark.parametrize("law", ["paper", "corrected"])
@pytest.mark.parametrize("gate", [True, False])
@pytest.mark.parametrize(("case", "P", "V"), PV_CASES, ids=[c[0] for c in PV_CASES])
def test_degenerate_cases_finite_and_bounded(case, P, V, law, gate):
    with np.errstate(all="ignore"):
        u = push(P, V, law=law, approach_gate=gate)
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 1.0)


@pytest.mark.parametrize("law", ["paper", "corrected"])
def test_degenerate_cases_batched_equal_one_by_one(law):
    P, V = pv_arrays()
    with np.errstate(all="ignore"):
        batched = push(P, V, law=law, known=np.ones(len(P), bool))
        single = np.array([push(p, v, law=law) for p, v in zip(P, V)])
    np.testing.assert_array_equal(batched, single)


@pytest.mark.parametrize("law", ["paper", "corrected"])
@pytest.mark.parametrize("V", [(1.0, 0.5), (0.0, 0.0)])
def test_agent_on_obstacle(law, V):
    # P = 0: d_m = 0 (or inf for V = 0) and P.V = 0: the approach gate is off -> 0.
    # Without the gate and V = (1, 0.5): cross = 0 -> s = +1; paper H = sgn(0) = +1, J = sgn(0) = +1;
    # corrected H = sgn(0.5) = +1, J = sgn(1) = +1; u = eta L / q = (1, -1). V = 0: no threat -> 0.
    np.testing.assert_array_equal(push((0.0, 0.0), V, law=law), [0.0, 0.0])
    expected = [1.0, -1.0] if V != (0.0, 0.0) else [0.0, 0.0]
    np.testing.assert_array_equal(push((0.0, 0.0), V, law=law, approach_gate=False), expected)
