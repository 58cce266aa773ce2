"""The avoidance-law checker: every registered law passes, broken laws are caught."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from reformation.avoidance import law_class, law_names, make_law
from reformation.avoidance.base import AvoidanceLaw
from reformation.avoidance.checker import LawCheckError, check_all_registered, check_law
from reformation.avoidance.sign_laws import CorrectedLaw, PaperLaw


@pytest.mark.parametrize("name", law_names())
def test_registered_law_passes(name):
    check_law(make_law(name))


def _fields(name):
    cls = law_class(name)
    return {f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else set()


SIGN_LAWS = [n for n in law_names() if {"approach_gate", "cross_sign", "min_axis_distance"} <= _fields(n)]


def test_sign_laws_found():
    assert {"paper", "corrected"} <= set(SIGN_LAWS)


@pytest.mark.parametrize("name", SIGN_LAWS)
@pytest.mark.parametrize("params", [{"approach_gate": False}, {"cross_sign": "textbook"}, {"min_axis_distance": 1e-9}])
def test_sign_law_variants_pass(name, params):
    check_law(make_law(name, params), seed=3)


def test_check_all_registered():
    assert check_all_registered() == law_names()


def test_law_check_error_is_assertion_error():
    assert issubclass(LawCheckError, AssertionError)


# --- broken laws -----------------------------------------------------------------------------


class _Base(AvoidanceLaw):
    name = "broken"
    rotation_equivariant = False

    def __call__(self, agent_pos, nominal_vel, perception):
        return np.zeros_like(agent_pos)


class NaNLaw(_Base):
    """NaN whenever the agent sits on an obstacle (a 0/0 it forgot to guard)."""

    def __call__(self, agent_pos, nominal_vel, perception):
        P = perception.position - agent_pos[:, :, None]
        with np.errstate(all="ignore"):
            u = P / np.linalg.norm(P, axis=-1, keepdims=True) ** 2
        return -np.where(perception.known[..., None], u, 0.0).sum(axis=2)


class AlwaysNaN(_Base):
    def __call__(self, agent_pos, nominal_vel, perception):
        return np.full(agent_pos.shape, np.nan)


class WrongShape(_Base):
    def __call__(self, agent_pos, nominal_vel, perception):
        return np.zeros(agent_pos.shape[:2] + (3,))


class PerObstacle(_Base):
    """Forgot to sum over obstacles: (B, N, M, 2)."""

    def __call__(self, agent_pos, nominal_vel, perception):
        return np.zeros(perception.position.shape)


class IntegerOutput(_Base):
    def __call__(self, agent_pos, nominal_vel, perception):
        return np.zeros(agent_pos.shape, dtype=int)


class ReturnsList(_Base):
    def __call__(self, agent_pos, nominal_vel, perception):
        return np.zeros(agent_pos.shape).tolist()


class Nondeterministic(_Base):
    def __init__(self):
        self._rng = np.random.default_rng(0)

    def __call__(self, agent_pos, nominal_vel, perception):
        return perception.known.any(axis=2)[..., None] * self._rng.normal(size=agent_pos.shape)


class PushesBlind(_Base):
    """Pushes along +x whether or not anything is known."""

    def __call__(self, agent_pos, nominal_vel, perception):
        return np.broadcast_to([0.1, 0.0], agent_pos.shape).copy()


class IgnoresKnown(_Base):
    """The paper law without its detection gate."""

    def __call__(self, agent_pos, nominal_vel, perception):
        P = perception.position - agent_pos[:, :, None]
        V = nominal_vel[:, :, None] - perception.velocity
        return PaperLaw().pairwise(P, V, np.ones(perception.known.shape, bool)).sum(axis=2)


class EmptyFails(_Base):
    """Crashes with M = 0 obstacles (max over an empty axis)."""

    def __call__(self, agent_pos, nominal_vel, perception):
        P = perception.position - agent_pos[:, :, None]
        closest = np.abs(P).max(axis=2)
        return np.where(perception.known.any(axis=2)[..., None], 0.0 * closest, 0.0)


class BatchCoupled(_Base):
    """Normalises by a statistic of the whole batch."""

    def __call__(self, agent_pos, nominal_vel, perception):
        P = perception.position - agent_pos[:, :, None]
        u = np.where(perception.known[..., None], -P, 0.0).sum(axis=2)
        return u / (1.0 + np.abs(agent_pos).mean())


class Absolute(_Base):
    """Depends on the absolute agent position (breaks translation invariance)."""

    def __call__(self, agent_pos, nominal_vel, perception):
        return np.where(perception.known.any(axis=2)[..., None], 0.01 * agent_pos, 0.0)


class MutatesInput(_Base):
    def __call__(self, agent_pos, nominal_vel, perception):
        perception.known[...] = False
        return np.zeros_like(agent_pos)


class Raises(_Base):
    def __call__(self, agent_pos, nominal_vel, perception):
        raise ZeroDivisionError("oops")


class FalseRotationClaim(_Base):
    """Claims rotation equivariance but always pushes along +x when something is known."""

    rotation_equivariant = True

    def __call__(self, agent_pos, nominal_vel, perception):
        return np.where(perception.known.any(axis=2)[..., None], np.array([0.1, 0.0]), 0.0)


class BadInfeasibleMask(_Base):
    """Reports infeasibility per obstacle instead of per agent."""

    def push(self, agent_pos, nominal_vel, perception, context=None):
        return self(agent_pos, nominal_vel, perception), perception.known


class NotALaw:
    """A bare callable: the simulator calls ``push``, which it does not have."""

    name = "broken"

    def __call__(self, agent_pos, nominal_vel, perception):
        return np.zeros_like(agent_pos)


BROKEN = [
    (BadInfeasibleMask, "must report infeasible agents as None or a bool array of shape"),
    (NotALaw, "must be an instance of reformation.avoidance.base.AvoidanceLaw"),
    (NaNLaw, "non-finite push"),
    (AlwaysNaN, "non-finite push"),
    (WrongShape, "must return shape"),
    (PerObstacle, "must return shape"),
    (IntegerOutput, "must return a float array"),
    (ReturnsList, "must return a numpy array"),
    (Nondeterministic, "not deterministic"),
    (PushesBlind, "pushes when no obstacle is known"),
    (IgnoresKnown, "pushes when no obstacle is known"),
    (EmptyFails, "raised ValueError"),
    (BatchCoupled, "not batch-consistent"),
    (Absolute, "not translation-invariant"),
    (MutatesInput, "modified its input perception.known"),
    (Raises, "raised ZeroDivisionError"),
    (FalseRotationClaim, "rotation_equivariant"),
]


@pytest.mark.parametrize(("cls", "message"), BROKEN, ids=[b[0].__name__ for b in BROKEN])
def test_checker_catches_broken_law(cls, message):
    with pytest.raises(LawCheckError, match=message) as info:
        check_law(cls())
    assert "'broken'" in str(info.value)      # the message names the law


@pytest.mark.parametrize("cls", [CorrectedLaw, PaperLaw])
def test_sign_laws_are_equivariant_under_90_degree_turns(cls):
    # With the sgn(0) = +1 tie break never hit (random continuous inputs), rotating P and V by
    # 90 degrees maps H -> J, J -> -H for the paper law (H' = sgn(P_y V_y V_x) = J,
    # J' = sgn(P_x V_x (-V_y)) = -H) and the per-axis denominators swap, so u rotates too.
    # Both laws keep rotation_equivariant = False because ties on the axes break it.
    claimed = dataclasses.make_dataclass(f"Claimed{cls.__name__}", [], bases=(cls,), frozen=True,
                                         namespace={"rotation_equivariant": True})
    check_law(claimed())


@pytest.mark.parametrize("seed", [1, 2, 12345])
def test_checker_verdict_does_not_depend_on_seed(seed):
    check_law(make_law("corrected"), seed=seed)
    with pytest.raises(LawCheckError, match="not translation-invariant"):
        check_law(Absolute(), seed=seed)
