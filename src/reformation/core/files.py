"""Files written whole or not at all: a temporary file in the same folder, renamed into place;
and TOML text laid out for reading (:func:`toml_text`)."""

from __future__ import annotations

import math
import numbers
import os
import re
import tempfile
import uuid
from pathlib import Path

__all__ = ["atomic_write_bytes", "toml_text"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all (any exception, ``KeyboardInterrupt``
    included, removes the temporary file)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_umask())      # mkstemp makes 0600; give the usual mode of a new file
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def toml_text(raw: dict) -> str:
    """``raw`` as TOML with arrays compact: an array of numbers on one line (wrapped near 100
    characters), an array of arrays one row per line (``positions``: a point per line,
    ``arcs``: an arc per line), not one number per line. A ``None`` value is left out (TOML
    has none; such a field reads back as its default, ``None``, e.g. ORCA's ``radius``).
    Arrays (NumPy's too) are laid out here; everything else is written by ``tomli_w``.

    Examples
    --------
    >>> print(toml_text({"agents": {"positions": [[0.0, 1.0], [2.0, 3.0]], "leader": 2, "radius": None}}), end="")
    [agents]
    positions = [
        [0.0, 1.0],
        [2.0, 3.0],
    ]
    leader = 2
    """
    import tomli_w

    token = f"reformation-array-{uuid.uuid4().hex}-"
    arrays: list[str] = []

    def swap(node):
        if hasattr(node, "tolist") and not isinstance(node, (str, bytes)):   # a NumPy array or scalar
            node = node.tolist()
        if isinstance(node, dict):
            return {k: swap(v) for k, v in node.items() if v is not None}
        if isinstance(node, (list, tuple)):
            if node and all(isinstance(x, dict) for x in node):          # an array of tables
                return [swap(x) for x in node]
            arrays.append(_array(node, 0))
            return f"{token}{len(arrays) - 1}"
        return node

    text = tomli_w.dumps(swap(raw))
    return re.sub(f'"{token}(\\d+)"', lambda m: arrays[int(m[1])], text)


def _scalar(x) -> str:
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):         # a NumPy scalar
        x = x.item()
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, numbers.Integral):
        return str(int(x))
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        return repr(float(x)) if math.isfinite(x) else ("inf" if x > 0 else "-inf")
    import tomli_w

    return tomli_w.dumps({"v": x})[4:].rstrip("\n")


def _array(a, level: int) -> str:
    if len(a) == 0:
        return "[]"
    pad, close = "    " * (level + 1), "    " * level
    if not any(isinstance(x, (list, tuple, dict)) for x in a):
        items = [_scalar(x) for x in a]
        line = "[" + ", ".join(items) + "]"
        if len(line) <= 100 or level > 0:
            return line
        rows, row = [], []                                  # a long flat array: wrapped lines
        for item in items:
            if row and len(pad) + len(", ".join(row + [item])) > 100:
                rows.append(", ".join(row))
                row = []
            row.append(item)
        rows.append(", ".join(row))
        return "[\n" + "".join(f"{pad}{r},\n" for r in rows) + close + "]"
    items = [_array(x, level + 1) if isinstance(x, (list, tuple)) else _scalar(x) for x in a]
    return "[\n" + "".join(f"{pad}{item},\n" for item in items) + close + "]"
