"""Avoidance laws behind one interface, looked up by name.

A law is a frozen dataclass whose fields are its parameters, called as

``law(agent_pos, nominal_vel, perception) -> u_obs``

with ``agent_pos`` and ``nominal_vel`` ``(B, N, 2)``, ``perception`` a
:class:`reformation.core.sensing.Perception` (``(B, N, M, ...)``) and the push ``u_obs``
``(B, N, 2)``, a velocity added to the nominal one. ``nominal_vel`` is the
pre-avoidance velocity (formation term plus leader drive), so the relative velocity
``V = v_i - v_o`` does not chatter with the push (NOTES.md).

A law that can fail to find a safe command (a QP or LP that is infeasible) also defines
``push_with_status(agent_pos, nominal_vel, perception) -> (u_obs, infeasible)`` with
``infeasible`` ``(B, N)`` bool; the simulator counts those agent-steps in the metrics
(``infeasible_steps``) instead of letting them pass unnoticed.

For large swarms the perception may be a :class:`reformation.core.sensing.PairPerception` (the
known (agent, obstacle) pairs only). A law that defines ``pair_push(agent_pos, nominal_vel,
pairs) -> u_obs`` works on the pairs; any other law gets the padded ``(B, N, K)``
:class:`~reformation.core.sensing.Perception` (:func:`apply_law` does the dispatch).

Register a new law with :func:`register`; every registered law must pass
:func:`reformation.avoidance.checker.check_law`.
"""

from __future__ import annotations

from reformation.config.validation import InputError, build, suggest

__all__ = ["register", "law_names", "law_class", "make_law", "switch_law", "apply_law"]

_REGISTRY: dict[str, type] = {}


def register(name: str):
    def deco(cls):
        if name in _REGISTRY:
            raise ValueError(f"avoidance law '{name}' is already registered")
        cls.name = name
        _REGISTRY[name] = cls
        return cls
    return deco


def law_names() -> list[str]:
    return sorted(_REGISTRY)


def law_class(name: str) -> type:
    try:
        return _REGISTRY[name]
    except KeyError:
        choices = sorted(_REGISTRY)
        raise InputError(f"avoidance.law must be one of {', '.join(choices)}; got {name!r}"
                         f"{suggest(str(name), choices)}") from None


def make_law(name: str, params: dict | None = None, *, path: str = "avoidance"):
    """Build law ``name`` from a parameter table, validating each field."""
    return build(law_class(name), params or {}, path, context=f" for law '{name}'")


def apply_law(law, agent_pos, nominal_vel, perception):
    """``(u_obs, infeasible)`` of ``law`` for a dense or a pair perception; ``infeasible`` is
    ``None`` for laws that cannot fail."""
    from reformation.core.sensing import PairPerception

    if isinstance(perception, PairPerception):
        if hasattr(law, "pair_push"):
            return law.pair_push(agent_pos, nominal_vel, perception), None
        perception = perception.padded()
    if hasattr(law, "push_with_status"):
        return law.push_with_status(agent_pos, nominal_vel, perception)
    return law(agent_pos, nominal_vel, perception), None


def switch_law(table: dict, name: str) -> dict:
    """The avoidance table for law ``name``.

    Parameters carry over only between laws of one family (class attribute ``family``,
    e.g. ``paper`` and ``corrected`` share ``"sign"``), where a shared name means the same
    thing; otherwise the new law starts from its own defaults (``gain`` of ``paper`` is
    not ``gain`` of ``apf``).
    """
    import dataclasses

    cls = law_class(name)
    old = table.get("law", "paper")
    same_family = old in _REGISTRY and getattr(_REGISTRY[old], "family", old) == getattr(cls, "family", name)
    if not same_family or not dataclasses.is_dataclass(cls):
        return {"law": name}
    accepted = {f.name for f in dataclasses.fields(cls)}
    return {"law": name, **{k: v for k, v in table.items() if k in accepted}}


from reformation.avoidance import sign_laws as _sign_laws  # noqa: E402,F401  (registers paper, corrected, none)
from reformation.avoidance import apf as _apf, cbf as _cbf, orca as _orca  # noqa: E402,F401  (registers apf, cbf, orca)
