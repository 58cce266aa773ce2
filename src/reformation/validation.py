"""Validation at the boundary: one error type, one-line messages.

Every message names the field, the constraint and the value received, e.g.
``topology.comm_range must be > 0; got -1.0``.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable

import numpy as np

__all__ = ["InputError", "suggest", "unknown_name_error", "check_finite_array"]


class InputError(ValueError):
    """Bad user input: a scenario field, an API argument or a CLI option."""


def suggest(name: str, choices: Iterable[str]) -> str:
    """Return ``"; did you mean 'x'?"`` for the closest choice, or ``""``."""
    match = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.5)
    return f"; did you mean '{match[0]}'?" if match else ""


def unknown_name_error(kind: str, name: str, choices: Iterable[str]) -> InputError:
    choices = sorted(choices)
    return InputError(
        f"unknown {kind} '{name}'{suggest(name, choices)} (valid: {', '.join(choices)})"
    )


def check_finite_array(field: str, value, *, shape: tuple | None = None, ndim: int | None = None) -> np.ndarray:
    """Convert ``value`` to a float array, checking numeric type, shape and finiteness.

    ``shape`` may contain ``None`` for a free axis.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{field} must be numeric; got {value!r}") from None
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
