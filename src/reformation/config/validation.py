"""Validation at the boundary: one error type, one-line messages.

Every message names the field, the constraint and the value received, e.g.
``topology.comm_range must be > 0; got -1.0``.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable

import numpy as np

__all__ = ["InputError", "suggest", "check_finite_array", "build", "check"]


class InputError(ValueError):
    """Bad user input: a scenario field, an API argument or a CLI option."""


def suggest(name: str, choices: Iterable[str]) -> str:
    """Return ``"; did you mean 'x'?"`` for the closest choice, or ``""``."""
    match = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.5)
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


def is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


# --- declarative field rules -------------------------------------------------------
# A rule converts a raw (TOML / API) value and raises InputError naming the field, the
# constraint and the value. Dataclass fields carry their rule in ``metadata["rule"]``;
# :func:`build` reads a table into such a dataclass, rejecting unknown keys.


def _fail(field: str, constraint: str, value) -> InputError:
    return InputError(f"{field} must be {constraint}; got {value!r}")


def number(*, gt: float | None = None, ge: float | None = None, lt: float | None = None, le: float | None = None, integer: bool = False):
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
        return int(value) if integer else float(value)
    return rule


def boolean(field, value):
    if not isinstance(value, bool):
        raise _fail(field, "true or false", value)
    return value


def one_of(*choices: str):
    def rule(field, value):
        if not isinstance(value, str) or value not in choices:
            hint = suggest(value, choices) if isinstance(value, str) else ""
            raise InputError(f"{field} must be one of {', '.join(choices)}; got {value!r}{hint}")
        return value
    return rule


def text(field, value):
    if not isinstance(value, str):
        raise _fail(field, "a string", value)
    return value


def vector2(field, value):
    arr = check_finite_array(field, value, shape=(2,))
    return tuple(float(x) for x in arr)


def points(*, min_count: int = 1):
    def rule(field, value):
        arr = check_finite_array(field, value, shape=(None, 2))
        if arr.shape[0] < min_count:
            raise _fail(field, f"a list of at least {min_count} [x, y] points", value)
        return tuple(tuple(float(x) for x in row) for row in arr)
    return rule


def optional(rule):
    def wrapped(field, value):
        return None if value is None else rule(field, value)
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
