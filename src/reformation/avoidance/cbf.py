"""Single-integrator control-barrier-function safety filter against the perceived obstacles.

Notation: ``X = p_i - p_o`` (agent minus obstacle), ``D_s`` the safety distance.

* barrier: ``h = |X|^2 - D_s^2`` (safe set ``h >= 0``);
* certificate: ``dh/dt >= -gamma h``, i.e. ``2 X . (v_i - v_o) >= -gamma h`` with ``v_o`` the
  perceived obstacle velocity: one half-plane ``a . v_i >= b`` per known obstacle,
  ``a = 2 X``, ``b = 2 X . v_o - gamma h``, used normalised, ``n = a / |a|``, ``beta = b / |a|``
  (m/s);
* filter: ``v_i = argmin |v - v_nom|^2`` subject to all of them, per agent.

Where the optimum has exactly one active constraint it is the projection onto that half-plane
(closed form, vectorised); otherwise the small QP is solved with OSQP through ``qpsolvers``,
one call per such agent (the only loop over agents, around the library call), its answer
snapped to the exact vertex the KKT conditions certify (SciPy's SLSQP restarts it where OSQP
stalls). Infeasible QPs are reported by :func:`cbf_filter`'s mask, never hidden; any other
solver failure raises.

Array shapes: ``agent_pos``, ``nominal_vel`` ``(B, N, 2)``; perception ``(B, N, M, ...)``;
``n`` ``(B, N, M, 2)``; ``beta``, ``usable`` ``(B, N, M)``; ``infeasible`` ``(B, N)``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from reformation.config.registry import register
from reformation.avoidance.base import AvoidanceLaw, dense_perception, with_wall_segments
from reformation.config.validation import number

__all__ = ["BarrierLaw", "cbf_filter", "barrier_constraints", "closest_feasible_qp", "SLACK_WEIGHT", "TOLERANCE"]

# Penalty on the squared slack (per (m/s)^2 of violation) in the relaxed QP of an infeasible
# agent: the best effort is argmin |v - v_nom|^2 + SLACK_WEIGHT * sum s_k^2, s >= 0.
SLACK_WEIGHT = 1e4
# A velocity is certified when it satisfies every normalised constraint within this (m/s).
TOLERANCE = 1e-6
# OSQP settings: tight tolerances and OSQP's polishing; our KKT snap makes the result exact.
_OSQP = dict(eps_abs=1e-8, eps_rel=1e-8, polish=True, max_iter=20_000)


def barrier_constraints(agent_pos, nominal_vel, perception, *, safety_distance, gamma):
    """The normalised barrier half-planes ``n . v >= beta`` of every (agent, obstacle) pair.

    Returns
    -------
    n : ndarray, shape (B, N, M, 2)
        Unit normal ``(p_i - p_o) / |p_i - p_o|``.
    beta : ndarray, shape (B, N, M)
        ``(2 X . v_o - gamma h) / (2 |X|)``, m/s.
    usable : ndarray of bool, shape (B, N, M)
        Known obstacles with ``X != 0``.
    impossible : ndarray of bool, shape (B, N, M)
        Known obstacles exactly on the agent (``X = 0``): the constraint reads
        ``0 >= gamma D_s^2``, which no velocity satisfies.
    """
    X = agent_pos[:, :, None] - perception.position
    h = X[..., 0] ** 2 + X[..., 1] ** 2 - safety_distance**2
    b = 2 * (X[..., 0] * perception.velocity[..., 0] + X[..., 1] * perception.velocity[..., 1]) - gamma * h
    norm_a = 2 * np.hypot(X[..., 0], X[..., 1])
    known = perception.known
    usable = known & (norm_a > 0)
    safe = np.where(norm_a > 0, norm_a, 1.0)
    n = 2 * X / safe[..., None]
    beta = b / safe
    return n, beta, usable, known & (norm_a == 0) & (b > 0)


def _osqp(P, q, G, h):
    import qpsolvers

    problem = qpsolvers.Problem(P, q, G, h)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")            # the status is read below, not lost
        solution = qpsolvers.solve_problem(problem, solver="osqp", **_OSQP)
    status = str(solution.extras["info"].status)
    return solution, status


def _vertex_polish(n, beta, v_nom, x):
    """The exact optimum at the vertex of the two constraints most nearly active at OSQP's
    ``x``, if the KKT conditions certify it (feasible, multipliers >= 0); else ``None``.

    In 2-D an optimum with two or more active constraints is a vertex; this snaps OSQP's
    iterate to it, so the result is exact to rounding (and rotates with its input)."""
    if len(beta) < 2:
        return None
    i, j = np.argsort(np.abs(n @ x - beta), kind="stable")[:2]
    N2 = np.array([n[i], n[j]])
    if abs(np.linalg.det(N2)) <= 1e-12:
        return None
    v = np.linalg.solve(N2, [beta[i], beta[j]])
    lam = np.linalg.solve(N2.T, 2 * (v - v_nom))          # 2 (v - v_nom) = sum lam_k n_k
    if np.all(lam >= -1e-12) and np.all(n @ v - beta >= -1e-12):
        return v
    return None


def _relaxed_polish(n, beta, v_nom, x):
    """The exact minimiser of ``|v - v_nom|^2 + SLACK_WEIGHT sum max(0, beta - n . v)^2`` for
    the set of constraints violated at OSQP's ``x``, if that set is self-consistent; else ``None``."""
    S = n @ x - beta < 0
    H = np.eye(2) + SLACK_WEIGHT * n[S].T @ n[S]
    v = np.linalg.solve(H, v_nom + SLACK_WEIGHT * n[S].T @ beta[S])
    r = n @ v - beta
    return v if np.all(r[S] < 0) and np.all(r[~S] >= 0) else None


def _slsqp_retry(n, beta, v_nom, x):
    from scipy.optimize import minimize

    start = x if x is not None and np.all(np.isfinite(x)) else v_nom
    res = minimize(lambda v: (v - v_nom) @ (v - v_nom), start, jac=lambda v: 2 * (v - v_nom), method="SLSQP",
                   constraints=[{"type": "ineq", "fun": lambda v: n @ v - beta, "jac": lambda v: n}],
                   options={"ftol": 1e-15, "maxiter": 500})
    return _vertex_polish(n, beta, v_nom, res.x) if res.success else None


def closest_feasible_qp(n, beta, v_nom):
    """``argmin |v - v_nom|^2`` s.t. ``n_k . v >= beta_k``, by OSQP (one agent).

    OSQP's answer is snapped to the exact optimum of the active set it identifies where the
    KKT conditions certify that optimum (an active-set polish, as OSQP's own), so the
    constraints hold to rounding.

    Parameters
    ----------
    n : ndarray, shape (K, 2)
    beta : ndarray, shape (K,)
    v_nom : ndarray, shape (2,)

    Returns
    -------
    v : ndarray, shape (2,)
        The optimum, or, when the constraints have no common point, the best effort of the
        relaxed QP ``argmin |v - v_nom|^2 + SLACK_WEIGHT sum s_k^2``, ``n_k . v + s_k >= beta_k``,
        ``s >= 0``.
    infeasible : bool

    Raises
    ------
    RuntimeError
        If OSQP neither solves the QP (or gets close enough to certify it) nor certifies it
        infeasible: a solver failure.
    """
    n, beta, v_nom = (np.asarray(a, float) for a in (n, beta, v_nom))
    K = len(beta)
    sol, status = _osqp(2 * np.eye(2), -2 * v_nom, -n, -beta)
    if "infeasible" not in status:
        exact = _vertex_polish(n, beta, v_nom, sol.x) if sol.x is not None and np.all(np.isfinite(sol.x)) else None
        if exact is not None:
            return exact, False
        if status == "solved":
            return sol.x.copy(), False
        # OSQP's ADMM stalls on thin, far-away feasible wedges: restart an active-set method
        # (SciPy's SLSQP) from its iterate and certify the vertex it reaches.
        exact = _slsqp_retry(n, beta, v_nom, sol.x)
        if exact is not None:
            return exact, False
        raise RuntimeError(f"cbf: OSQP failed on the barrier QP with status '{status}' "
                           f"(n = {n.tolist()}, beta = {beta.tolist()}, v_nom = {v_nom.tolist()})")
    P = np.diag(np.r_[2.0, 2.0, np.full(K, 2 * SLACK_WEIGHT)])
    q = np.r_[-2 * v_nom, np.zeros(K)]
    G = np.block([[-n, -np.eye(K)], [np.zeros((K, 2)), -np.eye(K)]])
    h = np.r_[-beta, np.zeros(K)]
    relaxed, status = _osqp(P, q, G, h)
    x = relaxed.x[:2] if relaxed.x is not None and np.all(np.isfinite(relaxed.x)) else None
    exact = _relaxed_polish(n, beta, v_nom, x) if x is not None else None
    if exact is not None:
        return exact, True
    if status == "solved":
        return x.copy(), True
    raise RuntimeError(f"cbf: OSQP failed on the relaxed barrier QP with status '{status}' "
                       f"(n = {n.tolist()}, beta = {beta.tolist()}, v_nom = {v_nom.tolist()})")


def cbf_filter(agent_pos, nominal_vel, perception, *, safety_distance, gamma, max_speed):
    r"""Barrier-certificate safety filter: the push and the agents it could not certify.

    Parameters
    ----------
    agent_pos, nominal_vel : ndarray, shape (B, N, 2)
    perception : reformation.core.sensing.Perception
        ``(B, N, M, ...)``; only known obstacles constrain.
    safety_distance : float
        ``D_s > 0``, m.
    gamma : float
        ``> 0``, 1/s, the class-K gain of ``dh/dt >= -gamma h``.
    max_speed : float
        ``> 0``, m/s. Applied after the QP to agents with a known obstacle, by scaling, as the
        Robotarium's ``magnitude_limit``; it can break the certificate (then flagged).

    Returns
    -------
    u : ndarray, shape (B, N, 2)
        ``v - v_nom``; zero for agents that perceive no known obstacle.
    infeasible : ndarray of bool, shape (B, N)
        True where the returned velocity is not certified: the constraints have no common
        point (an obstacle exactly on the agent, or several that hem it in; the relaxed QP's
        best effort is returned), or the speed cap moved the velocity out of the safe set.

    Raises
    ------
    RuntimeError
        If OSQP fails on a QP for a reason other than infeasibility.

    Notes
    -----
    Counting ``infeasible`` in the run metrics needs the simulator to call this function (or
    :meth:`BarrierLaw.filter`) instead of the law; that wiring belongs to the simulator.

    Examples
    --------
    An agent at the origin heading at 1 m/s straight for a static obstacle 1 m away,
    ``D_s = 0.5``, ``gamma = 1``: ``-2 v_x >= -0.75`` caps the approach at 0.375 m/s.

    >>> from reformation.core.sensing import Perception
    >>> obs = Perception(np.array([[[[1.0, 0.0]]]]), np.zeros((1, 1, 1, 2)), np.ones((1, 1, 1), bool))
    >>> u, bad = cbf_filter(np.zeros((1, 1, 2)), np.array([[[1.0, 0.0]]]), obs,
    ...                     safety_distance=0.5, gamma=1.0, max_speed=10.0)
    >>> u, bad
    (array([[[-0.625,  0.   ]]]), array([[False]]))
    """
    if perception.known.shape[2] == 0:
        return np.zeros_like(nominal_vel, dtype=float), np.zeros(nominal_vel.shape[:2], bool)
    n, beta, usable, impossible = barrier_constraints(agent_pos, nominal_vel, perception,
                                                      safety_distance=safety_distance, gamma=gamma)
    v_nom = nominal_vel
    slack = np.einsum("bnmk,bnk->bnm", n, v_nom) - beta                      # >= 0: satisfied
    violated = usable & (slack < 0)
    # Projection onto each violated half-plane; it is the optimum iff it satisfies all others.
    cand = v_nom[:, :, None] - np.where(violated, slack, 0.0)[..., None] * n  # (B, N, M, 2)
    cand_slack = np.einsum("bncx,bnkx->bnck", cand, n) - beta[:, :, None, :]  # (B, N, cand, con)
    M = beta.shape[2]
    own = np.eye(M, dtype=bool)
    ok = np.all(~usable[:, :, None, :] | own | (cand_slack >= -1e-12), axis=3) & violated
    has_closed = ok.any(axis=2)
    first = np.argmax(ok, axis=2)
    v = np.where(has_closed[..., None], np.take_along_axis(cand, first[..., None, None], axis=2)[:, :, 0], v_nom)
    infeasible = impossible.any(axis=2)
    need_qp = violated.any(axis=2) & ~has_closed
    for b, i in zip(*np.nonzero(need_qp)):            # the QP library call, per agent
        k = usable[b, i]
        v[b, i], bad = closest_feasible_qp(n[b, i, k], beta[b, i, k], v_nom[b, i])
        infeasible[b, i] |= bad
    active = perception.known.any(axis=2)
    speed = np.hypot(v[..., 0], v[..., 1])
    capped = active & (speed > max_speed)
    v = np.where(capped[..., None], v * (max_speed / np.where(capped, speed, 1.0))[..., None], v)
    residual = np.einsum("bnmk,bnk->bnm", n, v) - beta
    infeasible |= capped & np.any(usable & (residual < -TOLERANCE), axis=2)
    u = np.where(active[..., None], v - v_nom, 0.0)
    return u, infeasible


@register("cbf")
@dataclass(frozen=True)
class BarrierLaw(AvoidanceLaw):
    r"""Single-integrator barrier-certificate safety filter (Robotarium's ``si_barrier_cert``
    against moving obstacles).

    For agent ``i`` and each known obstacle ``o``, with ``X = p_i - p_o``:

    .. math::

        h_{io} = |X|^2 - D_s^2, \qquad
        \dot h_{io} \ge -\gamma h_{io}
        \iff 2 X \cdot (v_i - v_o) \ge -\gamma h_{io},

    and the filtered velocity is

    .. math::

        v_i = \arg\min_v |v - v_i^{nom}|^2 \quad \text{s.t.}\quad
        2 X_{io} \cdot v \ge 2 X_{io} \cdot v_o - \gamma h_{io} \ \ \forall o,

    then scaled to ``|v_i| <= max_speed``; the push is ``u = v_i - v_i^{nom}``. One active
    constraint: ``v_i = v^{nom} + max(0, beta - n . v^{nom}) n`` (projection); more: OSQP.

    Parameters
    ----------
    safety_distance : float
        ``D_s > 0``, m, the centre distance kept from every obstacle. Default 0.5 (agent and
        obstacle collision radii of 0.2 m plus a 0.1 m margin).
    gamma : float
        ``> 0``, 1/s. Larger lets the agent approach the boundary faster. Default 1.0.
    max_speed : float
        ``> 0``, m/s. Default 10.0, in practice no cap (``inf`` is not a TOML value).

    Notes
    -----
    The law returns the push only. Where the constraints are infeasible it returns the
    relaxed QP's best effort; :func:`cbf_filter` (or :meth:`filter`) also returns the mask
    of agents it could not certify, for the simulator to count.

    References
    ----------
    A. D. Ames, S. Coogan, M. Egerstedt, G. Notomista, K. Sreenath, P. Tabuada, "Control
    barrier functions: theory and applications", European Control Conference, 3420-3431,
    2019. L. Wang, A. D. Ames, M. Egerstedt, "Safety barrier certificates for collisions-free
    multirobot systems", IEEE Trans. Robotics 33(3), 661-674, 2017. Robotarium
    ``rps.utilities.barrier_certificates.create_single_integrator_barrier_certificate``.
    """

    safety_distance: float = field(default=0.5, metadata={"rule": number(gt=0)})
    gamma: float = field(default=1.0, metadata={"rule": number(gt=0)})
    max_speed: float = field(default=10.0, metadata={"rule": number(gt=0)})

    reference = "Ames et al. 2019; Wang, Ames, Egerstedt 2017; Robotarium si_barrier_cert"
    rotation_equivariant = True

    def filter(self, agent_pos, nominal_vel, perception):
        """:func:`cbf_filter` with this law's parameters: ``(u (B, N, 2), infeasible (B, N))``."""
        return cbf_filter(agent_pos, nominal_vel, perception, safety_distance=self.safety_distance,
                          gamma=self.gamma, max_speed=self.max_speed)

    def push(self, agent_pos, nominal_vel, perception, context=None):
        """``(u_obs, infeasible)``: the filter's push and the agents it could not certify. Against
        walls, one barrier per wall segment within the detection radius, ``|p - q|^2 - D_s^2``
        with ``q`` the segment's nearest point (:func:`~reformation.avoidance.base.with_wall_segments`):
        the squared distance to a segment has gradient ``2 (p - q)``, so the barrier is exact."""
        perception = with_wall_segments(perception, agent_pos, context)
        return self.filter(agent_pos, nominal_vel, dense_perception(perception))

    def __call__(self, agent_pos, nominal_vel, perception):
        return self.filter(agent_pos, nominal_vel, perception)[0]
