"""Writing a run to disk: ``metrics.json``, ``trajectory.npz``, ``scenario.toml``.

Every file is written to a temporary file in the same folder and renamed into place,
so an interrupted run never leaves a half-written file.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from reformation.config.scenario import dumps

__all__ = ["atomic_write_bytes", "save_run"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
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


def save_run(result, out_dir: Path, *, extra_metrics: dict | None = None) -> dict:
    """Write metrics, trajectory and resolved scenario of ``result`` to ``out_dir``."""
    import io

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = {"scenario": result.scenario.name, "law": result.scenario.avoidance.law, **result.metrics}
    if extra_metrics:
        metrics.update(extra_metrics)
    if result.trajectory:
        buf = io.BytesIO()
        np.savez_compressed(buf, **result.trajectory)
        atomic_write_bytes(out_dir / "trajectory.npz", buf.getvalue())
    atomic_write_bytes(out_dir / "scenario.toml", dumps(result.scenario).encode())
    atomic_write_bytes(out_dir / "metrics.json", (json.dumps(metrics, indent=2) + "\n").encode())
    return metrics
