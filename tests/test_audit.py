"""Tests for reformation.studies.audit: Theorem 1 and Lemma 1 of the paper, checked by sampling.

Notation (docs/paper.md): P = p_o - p_i, V = v_i - v_o, X = -P, a x b = a_x b_y - a_y b_x,
d_m = |P x V| / |V|.

Numbers measured by this audit (seed 0, samples 20000, dt 1e-3, R = 1, r = 0.8):

* corrected:                 d_m increases in 20000 / 20000 (share 1.0);
* paper (avoiding sign):     12307 / 20000 (share 0.61535), decreases in 7693 (0.38465);
* paper, cross_sign textbook: 7709 / 20000 by the finite step (share 0.38545); by the
  closed form exactly the paper's 7693 decreases turned into increases, 7693 / 20000
  (0.38465); the 16 configurations where the two definitions differ are steps that
  cross the relative-motion line (|P x V| < dt |u x V|).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reformation.studies import audit
from reformation.studies.audit import AuditResult, approach_audit, audit_table, first_order_change, lemma1_audit
from reformation.avoidance import make_law
from reformation.config.scenario import load_scenario, parse_scenario
from reformation.sim import build_model, simulate
from reformation.topology.resilience import step_bound_spectral
from reformation.config.validation import InputError

SAMPLES = 20000
#: Share of sampled approach configurations where the paper law increases d_m, measured
#: by this audit with seed 0, samples 20000 (dt 1e-3, R = 1, r = 0.8): 12307 / 20000.
PAPER_SHARE_SEED0 = 0.61535
#: The same for cross_sign = "textbook", finite step: 7709 / 20000.
TEXTBOOK_SHARE_SEED0 = 0.38545


def cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def d_m(P, V):
    return abs(cross(P, V)) / math.hypot(V[0], V[1])


@pytest.fixture(scope="module")
def results():
    return {
        "paper": approach_audit("paper", samples=SAMPLES, seed=0),
        "textbook": approach_audit(make_law("paper", {"cross_sign": "textbook"}), samples=SAMPLES, seed=0),
        "corrected": approach_audit("corrected", samples=SAMPLES, seed=0),
    }


# ---------------------------------------------------------------------------------------
# Theorem 1, sampled
# ---------------------------------------------------------------------------------------


def test_corrected_increases_d_m_everywhere(results):
    r = results["corrected"]
    assert isinstance(r, AuditResult) and r.law == "corrected"
    assert r.samples == SAMPLES == 20000
    assert r.increased == r.samples and r.share_increased == 1.0
    assert r.decreased == 0 and r.unchanged == 0 and r.counterexamples == ()
    assert r.closed_form_increased == r.samples and r.disagreements == 0
    assert r.mean_change > 0


def test_paper_share_is_strictly_between_0_and_1(results):
    r = results["paper"]
    print(f"paper: d_m increases in {r.increased}/{r.samples} = {r.share_increased:.5f}")
    assert r.law == "paper" and r.samples == SAMPLES
    assert 0 < r.share_increased < 1
    # Measured: 12307 / 20000 (seed 0): Theorem 1 fails in about 38% of approaches. Exact (the
    # audit is deterministic for a seed); cross-checked by test_shares_counted_by_hand.
    assert (r.increased, r.share_increased) == (12307, PAPER_SHARE_SEED0)
    assert r.increased + r.decreased + r.unchanged == r.samples
    assert r.unchanged == 0
    # For the paper law the finite step and the closed form agree everywhere.
    assert r.disagreements == 0
    assert r.closed_form_increased == r.increased and r.closed_form_decreased == r.decreased


def test_textbook_sign_is_the_mirror_image(results):
    paper, textbook = results["paper"], results["textbook"]
    print(f"textbook: d_m increases in {textbook.increased}/{textbook.samples} = {textbook.share_increased:.5f}")
    assert textbook.law == "paper (cross_sign=textbook)"
    # Measured: 7709 / 20000 (seed 0), below the paper's 12307; cross-checked by hand below.
    assert (textbook.increased, textbook.share_increased) == (7709, TEXTBOOK_SHARE_SEED0)
    assert textbook.share_increased < 0.5 < paper.share_increased
    # Same samples (same seed and gate), opposite s: the closed form flips exactly.
    assert textbook.closed_form_increased == paper.closed_form_decreased
    assert textbook.closed_form_decreased == paper.closed_form_increased
    # The finite step differs from the closed form only where one step crosses the line
    # (measured: 16 of 20000 with dt = 1e-3, 7709 - 7693: recorded, guards against change), and
    # not at all with a tiny step.
    assert textbook.disagreements == 16 == textbook.increased - paper.decreased
    assert approach_audit("paper:cross_sign=textbook", samples=SAMPLES, dt=1e-6).disagreements == 0


@pytest.mark.parametrize(("name", "params", "increased"), [
    ("paper", {}, 12307), ("textbook", {"cross_sign": "textbook"}, 7709), ("corrected", {}, 20000)])
def test_shares_counted_by_hand(results, name, params, increased):
    # The recorded counts, recounted without the audit's own step, threshold and tally: the
    # same sampled configurations (audit.sample_approach with default_rng(0), as approach_audit
    # draws them), the law's pushes, one Euler step P -> P - dt u of the relative position and
    # d_m = |P x V| / |V| before and after, written out here. Shared with the audit: the sampler
    # and the law.
    P, V = audit.sample_approach(SAMPLES, np.random.default_rng(0), detection_radius=1.0, protection_radius=0.8)
    law = make_law("corrected" if name == "corrected" else "paper", params)
    u = law.pairwise(P, V, np.ones(SAMPLES, bool))
    speed = np.hypot(V[:, 0], V[:, 1])
    before = np.abs(P[:, 0] * V[:, 1] - P[:, 1] * V[:, 0]) / speed
    Q = P - 1e-3 * u
    after = np.abs(Q[:, 0] * V[:, 1] - Q[:, 1] * V[:, 0]) / speed
    assert int((after > before).sum()) == increased == results[name].increased
    assert int((after < before).sum()) == results[name].decreased == SAMPLES - increased


def test_paper_counterexamples_really_decrease_d_m(results):
    r = results["paper"]
    assert len(r.counterexamples) == 5
    law = make_law("paper")
    for P, V, push, before, after in r.counterexamples:
        P, V, push = np.array(P), np.array(V), np.array(push)
        assert P @ V > 0 and np.linalg.norm(P) <= 1.0 and d_m(P, V) <= 0.8     # in the gate
        assert np.allclose(law.pairwise(P[None], V[None], np.array([True]))[0], push)
        assert before == pytest.approx(d_m(P, V), rel=1e-12)
        assert after == pytest.approx(d_m(P - 1e-3 * push, V), rel=1e-12)
        assert d_m(P - 1e-3 * push, V) < d_m(P, V)
        # One of P_x V_x, P_y V_y is negative (both positive always gives the right way).
        assert min(P[0] * V[0], P[1] * V[1]) < 0


def test_both_positive_products_never_fail():
    """When P_x V_x > 0 and P_y V_y > 0 the paper's factor sgn(P_l V_l) is +1: no failure."""
    rng = np.random.default_rng(1)
    P, V = audit.sample_approach(5000, rng, protection_radius=0.8)
    both = (P[:, 0] * V[:, 0] > 0) & (P[:, 1] * V[:, 1] > 0)
    u = make_law("paper").pairwise(P[both], V[both], np.ones(both.sum(), bool))
    assert both.sum() > 1000
    assert np.all(first_order_change(P[both], V[both], u) > 0)


def test_hand_configuration_paper_wrong_corrected_right():
    # P = (0.5, -0.1), V = (1, 0.3):
    #   P . V = 0.5 - 0.03 = 0.47 > 0 (approaching); P_x V_x = 0.5 > 0, P_y V_y = -0.03 < 0.
    #   P x V = 0.5 * 0.3 - (-0.1) * 1 = 0.25, |V| = sqrt(1.09) = 1.04403, d_m = 0.23946 <= 0.8.
    #   s = sgn(V_x P_y - V_y P_x) = sgn(-0.1 - 0.15) = -1.
    #   paper: H = sgn(P_x V_x V_y) = sgn(0.15) = +1, J = sgn(P_y V_y V_x) = sgn(-0.03) = -1,
    #          L = (s H, -s J) = (-1, -1); denominators max(|P_l|, q) = (0.5, 0.5),
    #          u = 0.5 * L / 0.5 = (-1, -1).
    #          u x V = (-1)(0.3) - (-1)(1) = 0.7; sgn(X x V) = sgn(-0.25) = -1;
    #          d(d_m)/dt = 0.7 * (-1) / 1.04403 = -0.67048 < 0: the wrong way.
    #          Finite step: (P - dt u) x V = 0.25 - 0.7 dt, so d_m falls.
    #   corrected: H = sgn(V_y) = +1, J = sgn(V_x) = +1, L = (-1, +1), u = (-1, 1);
    #          u x V = (-1)(0.3) - (1)(1) = -1.3; d(d_m)/dt = -1.3 * (-1) / 1.04403 = 1.24518 > 0.
    # Geometrically the obstacle lies right of the relative motion; the way out is the
    # left normal (-0.3, 1) / |V|: (-1, -1) . (-0.3, 1) = -0.7 < 0, (-1, 1) . (-0.3, 1) = 1.3 > 0.
    P, V = np.array([[0.5, -0.1]]), np.array([[1.0, 0.3]])
    known = np.array([True])
    u_paper = make_law("paper").pairwise(P, V, known)
    u_corr = make_law("corrected").pairwise(P, V, known)
    assert np.allclose(u_paper, [[-1.0, -1.0]])
    assert np.allclose(u_corr, [[-1.0, 1.0]])
    speed = math.sqrt(1.09)
    assert first_order_change(P, V, u_paper)[0] == pytest.approx(-0.7 / speed)
    assert first_order_change(P, V, u_corr)[0] == pytest.approx(1.3 / speed)
    dt = 1e-3
    before, after = audit.finite_step_change(P, V, u_paper, dt)
    assert before[0] == pytest.approx(0.25 / speed) and after[0] == pytest.approx((0.25 - 0.7 * dt) / speed)
    before, after = audit.finite_step_change(P, V, u_corr, dt)
    assert after[0] == pytest.approx((0.25 + 1.3 * dt) / speed)


coord = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
vel = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(px=coord, py=coord, vx=vel, vy=vel)
def test_hypothesis_corrected_push_increases_d_m(px, py, vx, vy):
    from hypothesis import assume

    P, V = np.array([[px, py]]), np.array([[vx, vy]])
    speed = math.hypot(vx, vy)
    assume(speed > 1e-6)
    assume(px * vx + py * vy > 0)                      # approaching
    assume(abs(cross(P[0], V[0])) / speed <= 0.8)      # inside the protection gate
    law = make_law("corrected")
    u = law.pairwise(P, V, np.array([True]))
    assert np.any(u != 0)
    assert first_order_change(P, V, u)[0] > 0
    before, after = audit.finite_step_change(P, V, u, 1e-3)
    assert after[0] > before[0]


def test_head_on_gives_a_push():
    # Exactly on the line (P x V = 0): sgn(0) := +1 gives a push, and d_m grows from 0.
    P, V = np.array([[0.5, 0.0]]), np.array([[1.0, 0.0]])
    for name in ("paper", "corrected"):
        u = make_law(name).pairwise(P, V, np.array([True]))
        assert np.linalg.norm(u) > 0
        assert first_order_change(P, V, u)[0] > 0


def test_none_law_goes_through_perception():
    r = approach_audit("none", samples=500)
    assert r.law == "none" and r.protection_radius is None
    assert r.unchanged == 500 and r.increased == r.decreased == 0 and r.mean_change == 0.0


def test_perception_path_matches_pairwise():
    """A law without ``pairwise`` is called through Perception; same push as pairwise."""
    law = make_law("paper")

    class Wrapped:                                  # __call__ only
        name = "wrapped-paper"
        protection_radius = law.protection_radius

        def __call__(self, agent_pos, nominal_vel, perception):
            return law(agent_pos, nominal_vel, perception)

    rng = np.random.default_rng(3)
    P, V = audit.sample_approach(300, rng, protection_radius=0.8)
    assert np.allclose(audit.law_push(Wrapped(), P, V), law.pairwise(P, V, np.ones(300, bool)))
    a, b = approach_audit(Wrapped(), samples=2000), approach_audit("paper", samples=2000)
    assert (a.increased, a.decreased) == (b.increased, b.decreased)


def test_sampling_respects_the_gate_and_seed():
    P, V = audit.sample_approach(4000, np.random.default_rng(0), detection_radius=1.0, protection_radius=0.8)
    assert P.shape == V.shape == (4000, 2)
    assert np.all(np.linalg.norm(P, axis=1) <= 1.0)
    assert np.all(np.einsum("ij,ij->i", P, V) > 0)
    assert np.all(np.abs(P[:, 0] * V[:, 1] - P[:, 1] * V[:, 0]) / np.linalg.norm(V, axis=1) <= 0.8)
    assert approach_audit("paper", samples=3000, seed=7) == approach_audit("paper", samples=3000, seed=7)


def test_audit_table_and_law_specs():
    rows = audit_table(["paper", "paper:cross_sign=textbook", ("corrected", {})], samples=2000)
    assert [r["law"] for r in rows] == ["paper", "paper (cross_sign=textbook)", "corrected"]
    assert json.loads(json.dumps(rows)) == rows
    assert rows[2]["share_increased"] == 1.0 and rows[2]["share_decreased"] == 0.0
    assert "counterexamples" not in rows[0] and rows[0]["counterexample_count"] == 5


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: approach_audit("paper", samples=0), "samples must be a positive integer"),
        (lambda: approach_audit("paper", dt=0.0), "dt must be > 0"),
        (lambda: approach_audit("paper", detection_radius=-1.0), "detection_radius must be > 0"),
        (lambda: approach_audit("papr"), r"avoidance.law must be one of .*; got 'papr'; did you mean 'paper'"),
        (lambda: approach_audit("paper:cross_sign"), "law parameter must be key=value"),
        (lambda: approach_audit("paper:cross_sign=sideways"), "cross_sign must be one of"),
        (lambda: approach_audit(42), "law must be"),
    ],
)
def test_bad_arguments(call, match):
    with pytest.raises(InputError, match=match):
        call()


# ---------------------------------------------------------------------------------------
# Lemma 1
# ---------------------------------------------------------------------------------------


def test_lemma1_is_false():
    r = lemma1_audit(samples=20000, seed=0)
    # Measured (seed 0): 9033 of 17868 configurations with |P| <= 1, d_m <= 0.8 recede (0.506).
    assert 0.4 < r.share_receding < 0.6
    P, V, dm = r.example
    assert np.dot(P, V) <= 0 and np.linalg.norm(P) <= 1.0 and dm <= 0.8
    # A receding obstacle straight behind: d_m = 0, P . V < 0. The literal paper pushes.
    P, V, known = np.array([[-0.3, 0.0]]), np.array([[1.0, 0.0]]), np.array([True])
    assert np.linalg.norm(make_law("paper", {"approach_gate": False}).pairwise(P, V, known)) > 0
    assert np.all(make_law("paper").pairwise(P, V, known) == 0)


# ---------------------------------------------------------------------------------------
# The literal discrete step (eps = 1, dt = 1) is unstable on the paper graph
# ---------------------------------------------------------------------------------------


def test_unit_step_exceeds_spectral_bound():
    s = load_scenario("paper-linear")
    bound = step_bound_spectral(s.formation.matrix, 4)
    assert bound == pytest.approx(0.408967, abs=1e-6)          # quoted in docs/paper.md
    assert s.formation.gain * 1.0 > bound
    with pytest.raises(InputError, match="formation.gain \\* simulation.dt must be <"):
        build_model(load_scenario("paper-linear", {"simulation.dt": 1.0, "sensing.sampling_period": 1.0}))
    A = s.formation.matrix.astype(float)
    Lg = (np.diag(A.sum(1)) - A)[:4, :4]
    x = np.ones(4)
    for _ in range(50):
        x = x - Lg @ x                                          # p(k+1) = p(k) + u_form, eps = 1
    assert np.linalg.norm(x) > 1e20


# ---------------------------------------------------------------------------------------
# Closed loop: one agent passing a static obstacle 0.1 m off its path
# ---------------------------------------------------------------------------------------


def one_agent(law, params=None):
    return parse_scenario({
        "name": "one-agent-pass",
        "simulation": {"dt": 0.01, "duration": 30.0},
        "agents": {"positions": [[0.0, 0.0]], "offsets": [[0.0, 0.0]], "leader": 1},
        "formation": {"adjacency": [[0]]},
        "leader": {"motion": "constant_velocity", "velocity": [0.2, 0.0], "start_time": 0.0,
                   "tracking_gain": 0.0},
        "sensing": {"mode": "oracle"},
        "avoidance": {"law": law, **(params or {})},
        "obstacles": [{"motion": "static", "position": [3.0, 0.1], "collision_radius": 0.2}],
    })


def test_closed_loop_sign_convention():
    clearance = {
        key: simulate(one_agent(law, params), record=False).metrics["min_clearance"]
        for key, law, params in [
            ("paper", "paper", {}),
            ("textbook", "paper", {"cross_sign": "textbook"}),
            ("corrected", "corrected", {}),
            ("none", "none", {}),
        ]
    }
    print(clearance)
    # Measured (dt 0.01): paper 0.80148, corrected 0.80148 (V_y = 0, so the two laws give
    # the same push), none 0.1 (the straight path), textbook 0.00077: the textbook sign
    # pulls the agent onto the line through the obstacle and holds it there (it chatters
    # across y = 0.1 every step) until it runs over the obstacle's centre.
    assert clearance["none"] == pytest.approx(0.1, abs=1e-9)
    assert clearance["textbook"] < clearance["none"]           # docs/paper.md: steers INTO it
    assert clearance["textbook"] < 0.01
    # recorded to rounding (they guard against change; the bound below is the physics)
    assert clearance["paper"] == pytest.approx(0.801483124518623, abs=1e-12)
    assert clearance["corrected"] == clearance["paper"]
    assert clearance["paper"] > 0.79 > clearance["none"]
