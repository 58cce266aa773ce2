"""Writing a run to disk: ``metrics.json``, ``trajectory.npz``, ``scenario.toml``.

Every file is written to a temporary file in the same folder and renamed into place,
so an interrupted run never leaves a half-written file.
"""

from __future__ import annotations

import json
from pathlib import Path

from reformation.config.scenario import dumps
from reformation.core.files import atomic_write_bytes

__all__ = ["atomic_write_bytes", "save_run"]


def save_run(result, out_dir: Path, *, extra_metrics: dict | None = None) -> dict:
    """Write metrics, trajectory and resolved scenario of ``result`` to ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = {"scenario": result.scenario.name, "law": result.scenario.avoidance.law, **result.metrics}
    if extra_metrics:
        metrics.update(extra_metrics)
    if result.trajectory:
        result.trajectory.save(out_dir / "trajectory.npz")
    atomic_write_bytes(out_dir / "scenario.toml", dumps(result.scenario).encode())
    atomic_write_bytes(out_dir / "metrics.json", (json.dumps(metrics, indent=2) + "\n").encode())
    return metrics
