"""Per-cell aggregates against values worked out by hand, the plots, and docs/studies.md's examples."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from reformation.studies.summary import markdown_summary, summarize, summary_rows, wilson

DOCS = Path(__file__).resolve().parents[2] / "docs" / "studies.md"


def wilson_by_hand(k, n, z=1.959963984540054):
    centre = (k + z * z / 2) / (n + z * z)
    half = z / (n + z * z) * math.sqrt(k * (n - k) / n + z * z / 4)
    return centre - half, centre + half


@pytest.mark.parametrize("k, n", [(0, 20), (2, 4), (20, 20), (7, 50), (1, 1)])
def test_wilson_interval_matches_the_formula(k, n):
    lo, hi = wilson(k, n)
    elo, ehi = wilson_by_hand(k, n)
    assert lo == pytest.approx(max(elo, 0.0), abs=1e-12) and hi == pytest.approx(min(ehi, 1.0), abs=1e-12)


def test_zero_collisions_in_twenty_is_not_a_zero_interval():
    lo, hi = wilson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.16113, abs=1e-5)             # (0 + z^2/2)/(n + z^2) * 2


def synthetic(folder: Path) -> Path:
    """Two cells of four episodes whose aggregates are worked out in the test below."""
    out = folder / "sw"
    (out / "results.parquet").mkdir(parents=True)
    t = pa.table({
        "cell": pa.array([0] * 4 + [1] * 4, pa.int64()),
        "law": pa.array(["paper"] * 4 + ["corrected"] * 4),
        "episode": pa.array([0, 1, 2, 3] * 2, pa.int64()),
        "avoidance.gain": pa.array([0.5] * 8),
        "min_clearance": pa.array([0.1, 0.3, 0.5, 0.7, 1.0, 1.0, 1.0, 1.0]),
        "collisions": pa.array([0, 2, 0, 1, 0, 0, 0, 0], pa.int64()),
        "links_broken": pa.array([1, 1, 2, 0, 0, 0, 0, 0], pa.int64()),
        "formation_restored": pa.array([True, False, True, True] + [True] * 4),
        "recovery_time": pa.array([None, 10.0, 12.0, None, None, None, None, None], pa.float64()),
        "wall_time": pa.array([0.1] * 8),
    })
    pq.write_table(t, out / "results.parquet" / "part-00001.parquet")
    return out


def test_summary_rows_by_hand(tmp_path):
    from reformation.studies.sweep import read_results

    rows = summary_rows(read_results(synthetic(tmp_path)))
    a, b = rows
    assert (a["cell"], a["law"], a["avoidance.gain"], a["episodes"]) == (0, "paper", 0.5, 4)
    assert a["collision_rate"] == 0.5                                     # episodes 1 and 3 of 4 hit
    assert (a["collision_rate_low"], a["collision_rate_high"]) == pytest.approx((0.150039, 0.849961), abs=1e-6)   # z = 1.959964: 0.5 -+ 0.349961
    assert a["restored_rate"] == 0.75
    assert a["min_clearance_mean"] == pytest.approx(0.4)
    assert a["min_clearance_std"] == pytest.approx(math.sqrt(0.2 / 3))       # ddof = 1
    assert (a["recovery_time_n"], a["recovery_time_mean"]) == (2, pytest.approx(11.0))
    assert a["recovery_time_std"] == pytest.approx(math.sqrt(2.0))
    assert a["links_broken_mean"] == 1.0
    assert b["collision_rate"] == 0.0 and b["recovery_time_n"] == 0 and b["recovery_time_mean"] is None
    assert b["min_clearance_std"] == 0.0
    md = markdown_summary(rows, ["avoidance.gain"])
    # Wilson(3, 4): centre (3 + z^2/2)/(4 + z^2) = 0.62753, half 0.32689 -> [0.301, 0.954]
    assert "| 0 | paper | 0.500 | 4 | 0.500 [0.150, 0.850] | 0.750 [0.301, 0.954] | 0.400 ± 0.258 |" in md
    assert "| 1 ± 0.816 | 11 ± 1.414 (n=2) |" in md                          # links [1, 1, 2, 0]: std sqrt(2/3)


def test_summarize_writes_tables_and_one_plot_per_quantity(tmp_path):
    out = synthetic(tmp_path)
    rows, md, files = summarize(out, formats=("png", "svg"))
    names = sorted(f.name for f in files)
    assert names == sorted(["summary.md", "summary.csv"] + [f"summary_{q}.{e}" for q in
                            ("collision_rate", "restored_rate", "min_clearance") for e in ("png", "svg")])
    assert (out / "summary.csv").read_text().splitlines()[0].startswith("cell,law,avoidance.gain,episodes,")


@pytest.mark.parametrize("grid, shape", [
    ({"avoidance.gain": [0.4, 0.8], "sensing.noise_std": [0.0, 0.01]}, "heat map"),
    ({"avoidance.gain": [0.4, 0.6, 0.8]}, "curves"),
    ({}, "bars"),
])
def test_plots_for_two_one_and_no_varying_keys(tmp_path, grid, shape):
    from reformation.studies.study import parse_study
    from reformation.studies.sweep import sweep

    study = parse_study({"study": {"scenario": "paper-linear", "laws": ["paper", "corrected"], "episodes": 2,
                                   "grid": {**grid, "simulation.duration": [5.0]}}})
    sweep(study, tmp_path / "out", workers=0)
    _, _, files = summarize(tmp_path / "out")
    pngs = [f for f in files if f.suffix == ".png"]
    assert len(pngs) == 3 and all(f.stat().st_size > 5000 for f in pngs), shape


def test_the_docs_examples_run_on_a_real_sweep(tmp_path, monkeypatch):
    pytest.importorskip("pandas")
    pytest.importorskip("polars")
    from reformation.studies.study import parse_study
    from reformation.studies.sweep import sweep

    study = parse_study({"study": {"scenario": "paper-linear", "laws": ["paper", "corrected"], "episodes": 2,
                                   "grid": {"avoidance.gain": [0.4, 0.8], "simulation.duration": [5.0]}}})
    sweep(study, tmp_path / "sweep-out", workers=0)
    monkeypatch.chdir(tmp_path)
    blocks = re.findall(r"```python\n(.*?)```", DOCS.read_text(), re.S)
    assert len(blocks) >= 2
    for code in blocks:
        exec(compile(code, str(DOCS), "exec"), {})
    duck = pytest.importorskip("duckdb")
    sql = re.search(r"`(SELECT law, avg\(min_clearance\) FROM .*? GROUP BY law)`", DOCS.read_text()).group(1)
    got = dict(duck.sql(sql).fetchall())
    assert set(got) == {"paper", "corrected"}
