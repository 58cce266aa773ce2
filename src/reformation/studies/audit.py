"""Audits of the paper's claims about the avoidance law: Theorem 1 and Lemma 1.

Theorem 1 of the paper says that the push of eqs. (4)-(8) makes the miss distance
``d_m`` (eq. 5) increase whenever the agent approaches an obstacle. This module samples
approach configurations as the law's gate sees them and counts, for each law, in how
many of them the push really increases ``d_m``.

Notation (docs/paper.md): ``P = p_o - p_i`` (obstacle minus agent), ``V = v_i - v_o`` (agent
minus obstacle), ``X = -P``, and ``a x b = a_x b_y - a_y b_x``. The miss distance is
``d_m = |P x V| / |V|``.

Two definitions of "the push ``u`` increases ``d_m``" are evaluated and compared:

* **finite step**: the agent is displaced by ``dt * u`` while the relative velocity stays
  the nominal ``V``, so ``d_m_after = |(P - dt u) x V| / |V|``; the change is
  ``d_m_after - d_m_before``;
* **closed form**: ``d(d_m)/dt = (u x V) sgn(X x V) / |V|``, the first-order term of the
  finite step (``|c - dt (u x V)| ~ |c| - dt sgn(c) (u x V)`` with ``c = P x V``).

The two can only differ when the step crosses the relative-motion line
(``|P x V| < dt |u x V|``), which needs ``d_m`` of order ``dt``; :class:`AuditResult`
reports how often that happens (``disagreements``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from reformation.avoidance import make_law
from reformation.core.sensing import Perception
from reformation.config.validation import InputError

__all__ = [
    "AuditResult",
    "LemmaResult",
    "cross",
    "sample_approach",
    "law_push",
    "first_order_change",
    "finite_step_change",
    "approach_audit",
    "lemma1_audit",
    "audit_table",
    "resolve_law",
    "law_label",
    "parse_law_spec",
    "closed_loop_audit",
]

#: Changes of ``d_m`` (in metres, finite step) or rates (m/s, closed form) at or below this
#: size, relative to the step, count as "unchanged".
_REL_TINY = 1e-9


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Scalar cross product ``a_x b_y - a_y b_x`` over the last axis.

    Parameters
    ----------
    a, b : numpy.ndarray
        Arrays of shape ``(..., 2)``.

    Returns
    -------
    numpy.ndarray
        Shape ``(...)``.
    """
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


@dataclass(frozen=True)
class AuditResult:
    """Outcome of :func:`approach_audit` for one law.

    Attributes
    ----------
    law : str
        The law's label: its registered name and any non-default parameter, e.g.
        ``"paper (cross_sign=textbook)"``.
    samples : int
        Number of approach configurations sampled.
    increased : int
        Configurations where the finite step increases ``d_m``.
    share_increased : float
        ``increased / samples``.
    decreased : int
        Configurations where the finite step decreases ``d_m``.
    unchanged : int
        Configurations where ``|d_m_after - d_m_before| <= 1e-9 dt`` (no push, or a push
        along the relative velocity).
    mean_change : float
        Mean of ``(d_m_after - d_m_before) / dt`` over all samples, m/s: the average rate
        at which the push moves the obstacle off the relative-motion line.
    counterexamples : tuple
        Up to ``n_counterexamples`` configurations where ``d_m`` decreased, each a tuple
        ``(P, V, push, d_m_before, d_m_after)`` with ``P``, ``V``, ``push`` as
        ``(x, y)`` tuples of floats.
    closed_form_increased : int
        Configurations where ``d(d_m)/dt = (u x V) sgn(X x V) / |V|`` is positive.
    closed_form_decreased : int
        Configurations where it is negative.
    disagreements : int
        Configurations where the sign of the finite-step change differs from the sign of
        the closed form (a step that crosses the relative-motion line).
    seed : int
        Seed of :func:`numpy.random.default_rng` used for the sampling.
    dt : float
        Step of the finite-step definition, s.
    detection_radius : float
        Largest ``|P|`` sampled, m.
    protection_radius : float or None
        The law's ``d_m`` gate (``None`` if the law has none).
    """

    law: str
    samples: int
    increased: int
    share_increased: float
    decreased: int
    unchanged: int
    mean_change: float
    counterexamples: tuple
    closed_form_increased: int = 0
    closed_form_decreased: int = 0
    disagreements: int = 0
    seed: int = 0
    dt: float = 1e-3
    detection_radius: float = 1.0
    protection_radius: float | None = None

    @property
    def share_decreased(self) -> float:
        """``decreased / samples``."""
        return self.decreased / self.samples if self.samples else 0.0

    def as_row(self) -> dict:
        """The result as a flat dict of plain Python values (no counterexamples)."""
        row = dataclasses.asdict(self)
        row.pop("counterexamples")
        row["share_decreased"] = self.share_decreased
        row["counterexample_count"] = len(self.counterexamples)
        return row


@dataclass(frozen=True)
class LemmaResult:
    """Outcome of :func:`lemma1_audit`.

    Attributes
    ----------
    samples : int
        Configurations with ``|P| <= R`` and ``d_m <= r`` (Lemma 1's hypothesis).
    receding : int
        Of those, configurations with ``P . V <= 0``, where eq. (6) fails.
    share_receding : float
        ``receding / samples``.
    example : tuple
        One receding configuration ``(P, V, d_m)``.
    """

    samples: int
    receding: int
    share_receding: float
    example: tuple


# ---------------------------------------------------------------------------------------
# Laws
# ---------------------------------------------------------------------------------------


def _parse_value(text: str):
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text.strip().strip("'\"")


def resolve_law(law):
    """A law object from a law, a registered name, ``(name, params)`` or ``"name:k=v,..."``.

    Parameters
    ----------
    law : object, str or tuple
        A law instance (returned unchanged); a registered name such as ``"corrected"``; a
        ``(name, params)`` pair; or a string ``"paper:cross_sign=textbook"`` whose
        comma-separated ``key=value`` items are parameters (``true``/``false``, numbers,
        otherwise strings).

    Returns
    -------
    object
        The law, built with :func:`reformation.avoidance.make_law`.

    Raises
    ------
    InputError
        For an unknown law name, parameter or value, or a malformed ``key=value`` item.
    """
    if isinstance(law, str) or (isinstance(law, tuple) and len(law) == 2 and isinstance(law[0], str)):
        name, params = parse_law_spec(law)
        return make_law(name, params)
    if not callable(law):
        raise InputError(f"law must be a law object, a name or (name, params); got {law!r}")
    return law


def law_label(law) -> str:
    """Registered name plus the parameters that differ from the defaults.

    Parameters
    ----------
    law : object
        A law instance.

    Returns
    -------
    str
        E.g. ``"paper"`` or ``"paper (cross_sign=textbook)"``.
    """
    name = getattr(law, "name", type(law).__name__)
    if not dataclasses.is_dataclass(law):
        return name
    changed = []
    for f in dataclasses.fields(law):
        default = f.default if f.default is not dataclasses.MISSING else None
        value = getattr(law, f.name)
        if value != default:
            changed.append(f"{f.name}={value}")
    return f"{name} ({', '.join(changed)})" if changed else name


def law_push(law, P: np.ndarray, V: np.ndarray) -> np.ndarray:
    """The push of ``law`` for ``K`` (agent, obstacle) pairs, all detected.

    Uses ``law.pairwise(P, V, known)`` where the law has it; otherwise calls the law with
    ``B = K`` episodes of one agent (at the origin, nominal velocity ``V``) and one obstacle
    (at ``P``, at rest) through a :class:`reformation.core.sensing.Perception`.

    Parameters
    ----------
    law : object
        An avoidance law.
    P, V : numpy.ndarray
        ``(K, 2)``: obstacle minus agent position, agent minus obstacle velocity.

    Returns
    -------
    numpy.ndarray
        ``(K, 2)`` push ``u_obs``.
    """
    P = np.asarray(P, float)
    V = np.asarray(V, float)
    K = P.shape[0]
    known = np.ones(K, dtype=bool)
    pairwise = getattr(law, "pairwise", None)
    if pairwise is not None:
        return np.asarray(pairwise(P, V, known), float)
    perception = Perception(
        position=P[:, None, None, :].copy(),
        velocity=np.zeros((K, 1, 1, 2)),
        known=known[:, None, None].copy(),
    )
    return np.asarray(law(np.zeros((K, 1, 2)), V[:, None, :].copy(), perception), float)[:, 0]


# ---------------------------------------------------------------------------------------
# Sampling and the two definitions
# ---------------------------------------------------------------------------------------


def sample_approach(
    samples: int,
    rng: np.random.Generator,
    *,
    detection_radius: float = 1.0,
    protection_radius: float | None = None,
    speed_range: tuple[float, float] = (1e-2, 10.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Approach configurations as the law's gate sees them.

    ``P`` is uniform on the disc ``|P| <= detection_radius`` (area measure); ``V`` has a
    uniform direction and a log-uniform magnitude in ``speed_range``. Only configurations
    with ``P . V > 0`` (approaching) and, if ``protection_radius`` is given,
    ``d_m = |P x V| / |V| <= protection_radius`` are kept. Rejection is done in vectorised
    batches until ``samples`` are collected.

    Parameters
    ----------
    samples : int
        Number of configurations to return.
    rng : numpy.random.Generator
        Source of randomness.
    detection_radius : float, optional
        ``R``, largest ``|P|``.
    protection_radius : float or None, optional
        ``r``, the ``d_m`` gate; ``None`` for none.
    speed_range : (float, float), optional
        Range of ``|V|``; the sign laws do not depend on it.

    Returns
    -------
    P, V : numpy.ndarray
        Two ``(samples, 2)`` arrays.
    """
    lo, hi = speed_range
    got_P, got_V, have = [], [], 0
    while have < samples:
        n = 2 * (samples - have) + 64
        rho = detection_radius * np.sqrt(rng.random(n))
        phi = rng.uniform(0.0, 2.0 * np.pi, n)
        P = rho[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
        speed = np.exp(rng.uniform(np.log(lo), np.log(hi), n))
        psi = rng.uniform(0.0, 2.0 * np.pi, n)
        V = speed[:, None] * np.stack([np.cos(psi), np.sin(psi)], axis=1)
        keep = np.einsum("ij,ij->i", P, V) > 0
        if protection_radius is not None:
            keep &= np.abs(cross(P, V)) / speed <= protection_radius
        got_P.append(P[keep])
        got_V.append(V[keep])
        have += int(keep.sum())
    return np.concatenate(got_P)[:samples], np.concatenate(got_V)[:samples]


def first_order_change(P: np.ndarray, V: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Closed-form ``d(d_m)/dt`` under the push ``u``: ``(u x V) sgn(X x V) / |V|``, ``X = -P``.

    Parameters
    ----------
    P, V, u : numpy.ndarray
        ``(..., 2)``: obstacle minus agent, agent minus obstacle velocity, the push.

    Returns
    -------
    numpy.ndarray
        ``(...)``, m/s; ``0`` where ``|V| = 0``. Where ``X x V = 0`` (the obstacle on the
        relative-motion line, ``d_m = 0``) ``d_m = |c|`` has no two-sided derivative; the
        forward one, ``|u x V| / |V| >= 0``, is returned (``d_m`` cannot fall below 0).
    """
    speed = np.linalg.norm(V, axis=-1)
    uv = cross(u, V)
    side = np.sign(cross(-P, V))
    rate = np.where(side == 0, np.abs(uv), uv * side)
    return np.divide(rate, speed, out=np.zeros_like(rate), where=speed > 0)


def finite_step_change(P: np.ndarray, V: np.ndarray, u: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``d_m`` before and after the agent moves by ``dt * u`` with ``V`` held fixed.

    Parameters
    ----------
    P, V, u : numpy.ndarray
        ``(..., 2)``.
    dt : float
        Step, s.

    Returns
    -------
    before, after : numpy.ndarray
        ``|P x V| / |V|`` and ``|(P - dt u) x V| / |V|``, shape ``(...)``.
    """
    speed = np.linalg.norm(V, axis=-1)
    before = np.abs(cross(P, V)) / speed
    after = np.abs(cross(P - dt * u, V)) / speed
    return before, after


# ---------------------------------------------------------------------------------------
# Audits
# ---------------------------------------------------------------------------------------


def approach_audit(
    law,
    *,
    samples: int = 20000,
    seed: int = 0,
    dt: float = 1e-3,
    detection_radius: float = 1.0,
    n_counterexamples: int = 5,
) -> AuditResult:
    """Theorem 1 audit: in how many approach configurations does the push increase ``d_m``?

    Configurations are drawn by :func:`sample_approach` (``|P| <= detection_radius``,
    ``P . V > 0``, ``d_m <= law.protection_radius`` if the law has one), the push is
    :func:`law_push`, and each configuration is classified by the finite step
    (:func:`finite_step_change`); the closed form (:func:`first_order_change`) is
    evaluated too and the sign disagreements counted.

    Parameters
    ----------
    law : object, str or tuple
        Anything :func:`resolve_law` accepts, e.g. ``"paper"``,
        ``make_law("paper", {"cross_sign": "textbook"})`` or ``"paper:cross_sign=textbook"``.
    samples : int, optional
        Number of configurations (> 0).
    seed : int, optional
        Seed of :func:`numpy.random.default_rng`.
    dt : float, optional
        Step of the finite-step definition (> 0), s.
    detection_radius : float, optional
        ``R`` (> 0), m.
    n_counterexamples : int, optional
        Most counterexamples kept (>= 0).

    Returns
    -------
    AuditResult

    Raises
    ------
    InputError
        For a bad argument or law.

    Examples
    --------
    >>> approach_audit("corrected", samples=1000).share_increased
    1.0
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise InputError(f"samples must be a positive integer; got {samples!r}")
    if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise InputError(f"dt must be > 0; got {dt!r}")
    if not (isinstance(detection_radius, (int, float)) and np.isfinite(detection_radius) and detection_radius > 0):
        raise InputError(f"detection_radius must be > 0; got {detection_radius!r}")
    law = resolve_law(law)
    r = getattr(law, "protection_radius", None)
    rng = np.random.default_rng(seed)
    P, V = sample_approach(int(samples), rng, detection_radius=detection_radius, protection_radius=r)
    u = law_push(law, P, V)
    before, after = finite_step_change(P, V, u, dt)
    change = after - before
    tiny = _REL_TINY * dt
    inc, dec = change > tiny, change < -tiny
    rate = first_order_change(P, V, u)
    cf_inc, cf_dec = rate > _REL_TINY, rate < -_REL_TINY
    disagree = (inc != cf_inc) | (dec != cf_dec)
    idx = np.flatnonzero(dec)[: max(int(n_counterexamples), 0)]
    counter = tuple(
        (tuple(map(float, P[k])), tuple(map(float, V[k])), tuple(map(float, u[k])), float(before[k]), float(after[k]))
        for k in idx
    )
    n = int(samples)
    return AuditResult(
        law=law_label(law), samples=n, increased=int(inc.sum()), share_increased=float(inc.sum()) / n,
        decreased=int(dec.sum()), unchanged=int(n - inc.sum() - dec.sum()), mean_change=float(change.mean() / dt),
        counterexamples=counter, closed_form_increased=int(cf_inc.sum()), closed_form_decreased=int(cf_dec.sum()),
        disagreements=int(disagree.sum()), seed=int(seed), dt=float(dt), detection_radius=float(detection_radius),
        protection_radius=None if r is None else float(r),
    )


def lemma1_audit(
    *, samples: int = 20000, seed: int = 0, detection_radius: float = 1.0, protection_radius: float = 0.8
) -> LemmaResult:
    """Lemma 1 audit: how often is a detected obstacle with ``d_m <= r`` *receding*?

    Lemma 1 claims that ``|P| <= R`` and ``d_m <= r`` imply ``P . V > 0`` (eq. 6). This
    samples ``P`` uniform on the disc and ``V`` with a uniform direction, keeps those with
    ``d_m <= r`` and counts the ones with ``P . V <= 0``.

    Parameters
    ----------
    samples : int, optional
        Number of candidate configurations drawn before the ``d_m`` filter.
    seed : int, optional
        Seed of :func:`numpy.random.default_rng`.
    detection_radius, protection_radius : float, optional
        ``R`` and ``r``, m.

    Returns
    -------
    LemmaResult
    """
    rng = np.random.default_rng(seed)
    rho = detection_radius * np.sqrt(rng.random(samples))
    phi = rng.uniform(0.0, 2.0 * np.pi, samples)
    P = rho[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    psi = rng.uniform(0.0, 2.0 * np.pi, samples)
    V = np.stack([np.cos(psi), np.sin(psi)], axis=1)
    keep = np.abs(cross(P, V)) <= protection_radius
    P, V = P[keep], V[keep]
    receding = np.einsum("ij,ij->i", P, V) <= 0
    k = int(np.argmax(receding)) if receding.any() else None
    example = () if k is None else (tuple(map(float, P[k])), tuple(map(float, V[k])), float(abs(cross(P[k], V[k]))))
    n = int(keep.sum())
    return LemmaResult(samples=n, receding=int(receding.sum()), share_receding=float(receding.sum()) / max(n, 1),
                       example=example)


def audit_table(laws: list, **kw) -> list[dict]:
    """:func:`approach_audit` for several laws, one flat dict per law (for a CLI table).

    Parameters
    ----------
    laws : list
        Items accepted by :func:`resolve_law`, e.g.
        ``["paper", "paper:cross_sign=textbook", "corrected"]``.
    **kw
        Passed to :func:`approach_audit` (``samples``, ``seed``, ``dt``,
        ``detection_radius``, ``n_counterexamples``).

    Returns
    -------
    list of dict
        :meth:`AuditResult.as_row` of each law, in order, JSON-serialisable.
    """
    return [approach_audit(law, **kw).as_row() for law in laws]


# ---------------------------------------------------------------------------------------
# Closed loop
# ---------------------------------------------------------------------------------------


def parse_law_spec(law) -> tuple[str, dict]:
    """Split a law spec into its registered name and parameter table.

    Parameters
    ----------
    law : str, tuple or object
        ``"name"``, ``"name:key=value,..."`` (values as in :func:`resolve_law`), a
        ``(name, params)`` pair, or a registered law instance (a dataclass: its fields).

    Returns
    -------
    (str, dict)

    Raises
    ------
    InputError
        For a malformed ``key=value`` item or an object that is none of these.

    Examples
    --------
    >>> parse_law_spec("paper:cross_sign=textbook,gain=0.4")
    ('paper', {'cross_sign': 'textbook', 'gain': 0.4})
    """
    if isinstance(law, tuple) and len(law) == 2 and isinstance(law[0], str):
        return law[0], dict(law[1] or {})
    if isinstance(law, str):
        name, _, rest = law.partition(":")
        params = {}
        for item in filter(None, (s.strip() for s in rest.split(","))):
            key, eq, value = item.partition("=")
            if not eq or not key.strip():
                raise InputError(f"law parameter must be key=value; got {item!r} in {law!r}")
            params[key.strip()] = _parse_value(value)
        return name.strip(), params
    name = getattr(law, "name", None)
    if isinstance(name, str) and callable(law):
        params = {f.name: getattr(law, f.name) for f in dataclasses.fields(law)} if dataclasses.is_dataclass(law) else {}
        return name, params
    raise InputError(f"law must be a name, 'name:key=value,...', (name, params) or a registered law; got {law!r}")


def _encounter_geometry(n: int, rng: np.random.Generator, *, detection_radius: float, max_miss: float,
                        min_relative_speed: float):
    """``n`` encounters: obstacle velocity, signed miss distance and start range (agent velocity apart)."""
    agent_speed = rng.uniform(0.1, 0.3)
    heading = rng.uniform(0.0, 2.0 * np.pi)
    v_a = agent_speed * np.array([np.cos(heading), np.sin(heading)])
    v_o = np.zeros((n, 2))
    todo = np.ones(n, bool)
    while todo.any():                                      # reject near-zero relative speed
        k = int(todo.sum())
        speed = rng.uniform(0.0, 0.3, k)
        psi = rng.uniform(0.0, 2.0 * np.pi, k)
        v_o[todo] = speed[:, None] * np.stack([np.cos(psi), np.sin(psi)], axis=1)
        todo = np.linalg.norm(v_a - v_o, axis=1) < min_relative_speed
    miss = rng.uniform(-max_miss, max_miss, n)
    start = detection_radius + rng.uniform(0.2, 0.6, n)   # outside R at t = 0; random phase to the samples
    return v_a, v_o, miss, start


def closed_loop_audit(
    laws,
    *,
    encounters: int = 200,
    seed: int = 0,
    dt: float = 0.02,
    sensing: str = "oracle",
    max_miss: float = 0.6,
    collision_radius: float = 0.2,
    detection_radius: float = 1.0,
    chunk: int = 50,
) -> list[dict]:
    """Closed-loop audit: one agent with a constant preferred velocity meets one moving obstacle.

    Where :func:`approach_audit` asks whether one push increases ``d_m``, this runs the
    whole encounter through :func:`reformation.sim.simulate` and asks whether the
    agent ends up closer than ``collision_radius`` to the obstacle.

    Each encounter: the agent is a lone leader whose nominal velocity is its reference
    velocity ``v_a`` (``leader.tracking_gain = 0``: a constant preferred velocity, not
    pulled back to a path); the obstacle moves linearly with ``v_o`` so that, without
    avoidance, the closest approach is a signed miss distance ``m`` uniform in
    ``+-max_miss``, reached after the relative distance has closed from
    ``R + U(0.2, 0.6)`` m. ``|v_a|`` is uniform in 0.1-0.3 m/s with a uniform heading,
    ``|v_o|`` uniform in 0-0.3 m/s with a uniform direction, ``|v_a - v_o| >= 0.1`` m/s.
    The run lasts until the relative distance has opened to ``R + 0.5`` m again.
    Geometry is drawn once from ``numpy.random.default_rng(seed)``, so all laws meet the
    same encounters (a paired comparison).

    Vectorised over the simulator's batch axis: encounters are run ``chunk`` at a time
    in one :func:`simulate` call, episode ``b`` placed in its own cell 1 km apart with
    its own obstacle (``M = chunk`` obstacles, each out of every other episode's
    detection range), so one call covers ``chunk`` different obstacle velocities. The
    agents of a chunk share ``v_a`` (the reference is per scenario); each chunk draws its
    own. A run raises ``RuntimeError`` if an agent drifted far enough from its cell to see
    another episode's obstacle (it does not happen with bounded pushes).

    Parameters
    ----------
    laws : sequence
        Items accepted by :func:`parse_law_spec`, e.g. ``["none", "paper", "corrected"]``.
    encounters : int, optional
        Number of encounters (>= 1).
    seed : int, optional
        Seed of the geometry.
    dt : float, optional
        Euler step, s. The sampling period is the multiple of ``dt`` nearest to 0.1 s.
    sensing : {"oracle", "estimate"}, optional
        ``oracle`` (default): true obstacle position and velocity within ``R``, which
        isolates the law from eq. (3); ``estimate``: eq. (3).
    max_miss : float, optional
        Largest nominal miss distance, m.
    collision_radius : float, optional
        Distance counted as a collision, m.
    detection_radius : float, optional
        ``R``, m; must exceed the law's protection radius.
    chunk : int, optional
        Encounters per :func:`simulate` call.

    Returns
    -------
    list of dict
        Per law: ``law`` (its spec), ``encounters``, ``collided`` (encounters whose minimum
        distance fell below ``collision_radius``), ``share_collided``,
        ``mean_min_clearance``, ``min_min_clearance``, ``nominal_collided`` (encounters with
        ``|m| < collision_radius``, what no avoidance gives up to discretisation), and the
        settings ``seed``, ``dt``, ``sensing``, ``collision_radius``.

    Examples
    --------
    >>> rows = closed_loop_audit(["none"], encounters=10)
    >>> rows[0]["collided"] == rows[0]["nominal_collided"]
    True
    """
    from reformation.config.scenario import parse_scenario
    from reformation.sim import simulate

    for name, value in (("encounters", encounters), ("chunk", chunk)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InputError(f"{name} must be a positive integer; got {value!r}")
    for name, value in (("dt", dt), ("max_miss", max_miss), ("detection_radius", detection_radius)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
            raise InputError(f"{name} must be > 0; got {value!r}")
    if isinstance(collision_radius, bool) or not isinstance(collision_radius, (int, float)) or not collision_radius >= 0:
        raise InputError(f"collision_radius must be >= 0; got {collision_radius!r}")
    if sensing not in ("oracle", "estimate"):
        raise InputError(f"sensing must be one of oracle, estimate; got {sensing!r}")
    specs = [parse_law_spec(law) for law in laws]
    if not specs:
        raise InputError("laws must name at least one avoidance law; got none")
    rng = np.random.default_rng(seed)
    spacing = 1000.0
    sampling = max(1, round(0.1 / dt)) * dt
    chunks = []                                           # geometry first: the same for every law
    for lo in range(0, int(encounters), int(chunk)):
        n = min(int(chunk), int(encounters) - lo)
        chunks.append(_encounter_geometry(n, rng, detection_radius=detection_radius, max_miss=max_miss,
                                          min_relative_speed=0.1))
    clearance = {k: [] for k in range(len(specs))}
    nominal_hits = 0
    for v_a, v_o, miss, start in chunks:
        n = len(miss)
        V = v_a[None] - v_o                                                # (n, 2) agent minus obstacle
        speed = np.linalg.norm(V, axis=1)
        normal = np.stack([-V[:, 1], V[:, 0]], axis=1) / speed[:, None]
        t_close = start / speed
        P0 = miss[:, None] * normal + V * t_close[:, None]                # obstacle minus agent at t = 0
        cells = np.stack([spacing * np.arange(n), np.zeros(n)], axis=1)   # (n, 2)
        duration = float(np.ceil(((start + detection_radius + 0.5) / speed).max() / dt) * dt)
        nominal_hits += int((np.abs(miss) < collision_radius).sum())
        obstacles = [{"motion": "linear", "position": (cells[k] + P0[k]).tolist(), "velocity": v_o[k].tolist(),
                      "collision_radius": float(collision_radius)} for k in range(n)]
        for j, (name, params) in enumerate(specs):
            raw = {
                "name": "closed-loop-audit",
                "simulation": {"dt": float(dt), "duration": duration, "seed": int(seed)},
                "agents": {"positions": [[0.0, 0.0]], "offsets": [[0.0, 0.0]], "leader": 1},
                "formation": {"adjacency": [[0]]},
                "leader": {"motion": "constant_velocity", "velocity": v_a.tolist(), "tracking_gain": 0.0},
                "sensing": {"detection_radius": float(detection_radius), "sampling_period": sampling, "mode": sensing},
                "avoidance": {"law": name, **params},
                "obstacles": obstacles,
            }
            scenario = parse_scenario(raw, source=f"closed-loop audit, law {name!r}")
            steps = scenario.simulation.steps
            scenario = scenario.replace(simulation=dataclasses.replace(scenario.simulation, record_every=steps))
            result = simulate(scenario, initial_positions=cells[:, None, :].copy(), record=True)
            final = result.trajectory["positions"][-1][:, 0]                # (n, 2)
            drift = np.linalg.norm(final - (cells + v_a * steps * dt), axis=1).max()
            if drift > spacing / 2 - 2 * detection_radius:
                raise RuntimeError(f"closed-loop audit: an agent of law {name!r} drifted {drift:.1f} m from its "
                                   f"cell; episodes may see each other's obstacles")
            clearance[j] += [m["min_clearance"] for m in result.episode_metrics]
    rows = []
    for j, law in enumerate(laws):
        c = np.asarray(clearance[j], float)
        hit = int((c < collision_radius).sum())
        rows.append({
            "law": law if isinstance(law, str) else law_label(resolve_law(law)),
            "encounters": int(encounters), "collided": hit, "share_collided": hit / int(encounters),
            "mean_min_clearance": float(c.mean()), "min_min_clearance": float(c.min()),
            "nominal_collided": nominal_hits, "seed": int(seed), "dt": float(dt), "sensing": sensing,
            "collision_radius": float(collision_radius),
        })
    return rows
