"""Validation at the boundary: one error type, one-line messages.

Every message names the field, the constraint and the value received, e.g.
``topology.comm_range must be > 0; got -1.0``.
"""

from __future__ import annotations

import difflib
import math
import weakref
from collections.abc import Iterable

import numpy as np

__all__ = ["InputError", "suggest", "check_finite_array", "validate_adjacency", "build", "check", "readonly", "is_held",
           "describe", "described"]


class InputError(ValueError):
    """Bad user input: a scenario field, an API argument or a CLI option."""


def suggest(name: str, choices: Iterable[str]) -> str:
    """Return ``"; did you mean 'x'?"`` for the closest choice, or ``""``."""
    choices = list(choices)
    match = ([c for c in choices if c.lower() == str(name).lower()]
             or difflib.get_close_matches(name, choices, n=1, cutoff=0.5))
    return f"; did you mean '{match[0]}'?" if match else ""


def check_finite_array(field: str, value, *, shape: tuple | None = None, ndim: int | None = None) -> np.ndarray:
    """Convert ``value`` to a float array, checking numeric type, shape and finiteness.

    ``shape`` may contain ``None`` for a free axis.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        want = "numeric" if shape is None else "numeric with shape (" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise InputError(f"{field} must be {want}; got {value!r}") from None
    if ndim is not None and arr.ndim != ndim:
        raise InputError(f"{field} must be a {ndim}-D array; got shape {arr.shape}")
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))
        if not ok:
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            raise InputError(f"{field} must have shape {want}; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{field} must be finite; got {value!r}")
    return arr


def validate_adjacency(A, *, field: str = "adjacency") -> np.ndarray:
    """Check an adjacency matrix and return it as an ``int8`` array.

    Parameters
    ----------
    A : array_like
        Square 0/1 matrix, ``a_ij = 1`` when agent ``j`` sends to agent ``i``.
    field : str, optional
        Name used in error messages.

    Returns
    -------
    numpy.ndarray
        A copy of ``A`` with dtype ``int8``.

    Raises
    ------
    InputError
        If ``A`` is not numeric, not 2-D, not square, empty, not finite, has entries other
        than 0 and 1, or has a nonzero diagonal (self-loop).
    """
    try:
        arr = np.asarray(A, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{field} must be a numeric matrix; got {A!r}") from None
    if arr.ndim != 2:
        raise InputError(f"{field} must be a 2-D matrix; got shape {arr.shape}")
    if arr.shape[0] != arr.shape[1]:
        raise InputError(f"{field} must be square; got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise InputError(f"{field} must have at least one agent; got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        i, j = map(int, np.argwhere(bad)[0])
        raise InputError(f"{field} must be finite; got {arr[i, j]} at ({i}, {j})")
    bad = (arr != 0) & (arr != 1)
    if bad.any():
        i, j = map(int, np.argwhere(bad)[0])
        raise InputError(f"{field} entries must be 0 or 1; got {arr[i, j]:g} at ({i}, {j})")
    diag = np.flatnonzero(np.diag(arr))
    if diag.size:
        i = int(diag[0])
        raise InputError(f"{field} must have a zero diagonal (no self-loops); got 1 at ({i}, {i})")
    return arr.astype(np.int8)


_HELD: weakref.WeakValueDictionary = weakref.WeakValueDictionary()     # id -> array made by readonly()


def readonly(arr: np.ndarray) -> np.ndarray:
    """``arr`` marked read-only (in place) and returned; :func:`is_held` knows it from then on."""
    arr.setflags(write=False)
    _HELD[id(arr)] = arr
    return arr


def is_held(value) -> bool:
    """Whether ``value`` is an array a rule made (read-only, validated): kept without a copy."""
    return isinstance(value, np.ndarray) and _HELD.get(id(value)) is value


def is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


# --- declarative field rules -------------------------------------------------------
# A rule converts a raw (TOML / API) value and raises InputError naming the field, the
# constraint and the value. Dataclass fields carry their rule in ``metadata["rule"]``;
# :func:`build` reads a table into such a dataclass, rejecting unknown keys. Each rule
# also says what it accepts (:func:`describe`), which the scenario reference
# (:mod:`reformation.config.schema`) prints.


def described(kind: str, constraint: str):
    """Decorator: mark a rule with what it accepts, ``kind`` (the TOML type, e.g. ``float``,
    ``[x, y]``) and ``constraint`` (e.g. ``> 0``), as :func:`describe` reads them."""
    def deco(rule):
        rule.kind, rule.constraint = kind, constraint
        return rule
    return deco


def describe(rule) -> tuple[str, str]:
    """``(kind, constraint)`` of a rule made here (or marked with :func:`described`);
    ``("", "")`` for a rule that does not say."""
    return getattr(rule, "kind", ""), getattr(rule, "constraint", "")


def _fail(field: str, constraint: str, value) -> InputError:
    return InputError(f"{field} must be {constraint}; got {value!r}")


def number(*, gt: float | None = None, ge: float | None = None, lt: float | None = None, le: float | None = None, integer: bool = False):
    bounds = [f"{sym} {b:g}" for b, sym in ((gt, ">"), (ge, ">="), (lt, "<"), (le, "<=")) if b is not None]

    @described("integer" if integer else "float", ", ".join(bounds) or ("any integer" if integer else "finite"))
    def rule(field, value):
        kind = "an integer" if integer else "a finite number"
        if integer:
            if not isinstance(value, int) or isinstance(value, bool):
                raise _fail(field, kind, value)
        elif not is_number(value):
            raise _fail(field, kind, value)
        for bound, ok, sym in ((gt, lambda v, b: v > b, ">"), (ge, lambda v, b: v >= b, ">="),
                               (lt, lambda v, b: v < b, "<"), (le, lambda v, b: v <= b, "<=")):
            if bound is not None and not ok(value, bound):
                raise _fail(field, f"{sym} {bound}", value)
        return int(value) if integer else float(value) + 0.0     # + 0.0: -0.0 becomes 0.0 (numpy refuses scale -0.0)
    return rule


@described("boolean", "true or false")
def boolean(field, value):
    if not isinstance(value, bool):
        raise _fail(field, "true or false", value)
    return value


def one_of(*choices: str, aliases: dict | None = None):
    """A string among ``choices``; ``aliases`` maps accepted synonyms to their choice (the
    rule returns the choice, so a resolved file writes one word)."""
    aliases = dict(aliases or {})
    also = {c: [a for a, to in aliases.items() if to == c] for c in choices}
    listed = ", ".join(c + (f" (or {' or '.join(also[c])})" if also[c] else "") for c in choices)

    @described("string", f"one of {listed}")
    def rule(field, value):
        if isinstance(value, str) and value in aliases:
            return aliases[value]
        if not isinstance(value, str) or value not in choices:
            hint = suggest(value, choices) if isinstance(value, str) else ""
            raise InputError(f"{field} must be one of {listed}; got {value!r}{hint}")
        return value
    rule.choices, rule.aliases = choices, aliases
    return rule


@described("string", "any string")
def text(field, value):
    if not isinstance(value, str):
        raise _fail(field, "a string", value)
    return value


@described("[x, y]", "two finite numbers")
def vector2(field, value):
    if isinstance(value, (list, tuple)) and len(value) == 2 and is_number(value[0]) and is_number(value[1]):
        return (float(value[0]), float(value[1]))           # the common case, without NumPy
    arr = check_finite_array(field, value, shape=(2,))
    return tuple(float(x) for x in arr)


def points(*, min_count: int = 1):
    @described("[[x, y], ...]", f"at least {min_count} point{'s' if min_count != 1 else ''}, finite")
    def rule(field, value):
        arr = check_finite_array(field, value, shape=(None, 2))
        if arr.shape[0] < min_count:
            raise _fail(field, f"a list of at least {min_count} [x, y] points", value)
        return tuple(tuple(float(x) for x in row) for row in arr)
    return rule


def _finite_array(field, value, **kw) -> np.ndarray:
    """:func:`check_finite_array`; an array that fails is shown in the message as its nested list."""
    try:
        return check_finite_array(field, value, **kw)
    except InputError:
        if isinstance(value, np.ndarray):
            check_finite_array(field, value.tolist(), **kw)
        raise


def point_array(*, min_count: int = 1):
    """Like :func:`points`, but the value is kept as a read-only ``(P, 2)`` float array,
    checked vectorised (one conversion, one finiteness test)."""
    @described("[[x, y], ...]", f"at least {min_count} point{'s' if min_count != 1 else ''}, finite")
    def rule(field, value):
        arr = _finite_array(field, value, shape=(None, 2))
        if arr.shape[0] < min_count:
            raise _fail(field, f"a list of at least {min_count} [x, y] points",
                        value.tolist() if isinstance(value, np.ndarray) else value)
        return readonly(np.array(arr, dtype=float))      # a copy: never a view of the caller's array
    return rule


@described("[float, ...]", "finite")
def float_array(field, value):
    """A 1-D finite float array, kept read-only."""
    return readonly(np.array(_finite_array(field, value, ndim=1), dtype=float))


def optional(rule):
    """``rule``, or ``None`` (the field left out)."""
    def wrapped(field, value):
        return None if value is None else rule(field, value)
    wrapped.kind, wrapped.constraint = describe(rule)
    return wrapped


def build(cls, table, path: str, *, context: str = ""):
    """Instantiate dataclass ``cls`` from a mapping, validating every field by its rule."""
    import dataclasses

    if table is None:
        table = {}
    if not isinstance(table, dict):
        raise InputError(f"{path} must be a table; got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in table:
        if key not in fields:
            valid = f" (valid: {', '.join(fields)})" if fields else " (it takes no parameters)"
            raise InputError(f"unknown key '{path}.{key}'{context}{suggest(key, fields)}{valid}")
    values = {}
    for name, f in fields.items():
        if name in table:
            rule = f.metadata.get("rule")
            values[name] = rule(f"{path}.{name}", table[name]) if rule else table[name]
    return cls(**values)


def check(obj, path: str):
    """Re-run every field rule of dataclass instance ``obj`` (for objects built in Python)."""
    import dataclasses

    for f in dataclasses.fields(obj):
        rule = f.metadata.get("rule")
        if rule is not None:
            rule(f"{path}.{f.name}", getattr(obj, f.name))
    return obj
