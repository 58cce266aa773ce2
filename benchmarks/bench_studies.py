"""Study throughput on Dask beside the loops a user would write by hand, in the same run.

Measured, for one study (paper-linear, full length, two laws, a grid of cells, a batch of
episodes per cell):

* **in-process loop**: every cell one after another in this process (``workers=0``), the
  peer a user writes by hand;
* **ProcessPoolExecutor(2)**: the cells mapped over two processes of the standard library
  (what ``compare --jobs`` used before it ran on Dask);
* **Dask, 1 and 2 workers**: ``sweep`` on a LocalCluster of that many worker processes,
  rows streamed into the Parquet dataset (cluster start-up timed apart).

Then the overhead per task (tiny cells, one 0.05 s episode each, Dask against the
in-process loop) and the writer alone (rows per second into Parquet).

    python benchmarks/bench_studies.py            # prints the tables
    python benchmarks/bench_studies.py --write    # and puts them into docs/studies.md
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")      # before NumPy loads: one thread per process, as a Dask worker
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, write_block  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "studies.md"
BEGIN, END = "<!-- bench_studies: begin -->", "<!-- bench_studies: end -->"


def _study(cells_per_law: int, episodes: int, duration: float | None = None):
    from reformation.studies.study import parse_study

    gains = [round(0.3 + 0.7 * k / max(cells_per_law - 1, 1), 4) for k in range(cells_per_law)]
    grid = {"avoidance.gain": gains}
    if duration is not None:
        grid["simulation.duration"] = [duration]
    return parse_study({"study": {"scenario": "paper-linear", "laws": ["paper", "corrected"], "episodes": episodes,
                                  "randomization": {"position_std": 0.2}, "grid": grid}})


def _timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def throughput(cells_per_law: int, episodes: int) -> tuple[list[tuple], dict]:
    from reformation.studies.engine import cluster
    from reformation.studies.study import run_cell
    from reformation.studies.sweep import sweep

    study = _study(cells_per_law, episodes)
    tasks = [study.task(c) for c in study.cells]
    agent_steps = len(study) * episodes * study.scenario.agents.count * round(
        study.scenario.simulation.duration / study.scenario.simulation.dt)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        t_loop, _ = _timed(lambda: sweep(study, Path(tmp) / "loop", workers=0))
        rows.append(("in-process loop (workers=0)", t_loop, None))
        with ProcessPoolExecutor(2) as pool:
            list(pool.map(run_cell, tasks[:2]))                         # start the processes first
            t_pool, _ = _timed(lambda: list(pool.map(run_cell, tasks)))
        rows.append(("ProcessPoolExecutor(2), no dataset", t_pool, None))
        for w in (1, 2):
            t_start = time.perf_counter()
            with cluster(w) as client:
                start = time.perf_counter() - t_start
                t, _ = _timed(lambda: sweep(study, Path(tmp) / f"dask{w}", client=client))
            rows.append((f"Dask, {w} worker{'s' if w > 1 else ''} (sweep)", t, start))
        size = sum(p.stat().st_size for p in (Path(tmp) / "dask2" / "results.parquet").glob("part-*.parquet"))
    return rows, {"cells": len(study), "episodes": episodes, "agent_steps": agent_steps,
                  "bytes_per_row": size / (len(study) * episodes)}


def overhead(n_cells: int = 200) -> dict:
    from reformation.studies.engine import cluster
    from reformation.studies.sweep import sweep

    study = _study(n_cells // 2, 1, duration=0.05)
    with tempfile.TemporaryDirectory() as tmp:
        t_loop, _ = _timed(lambda: sweep(study, Path(tmp) / "loop", workers=0))
        with cluster(1) as client:
            t_dask, _ = _timed(lambda: sweep(study, Path(tmp) / "dask", client=client))
    return {"cells": len(study), "loop_ms": 1e3 * t_loop / len(study), "dask_ms": 1e3 * t_dask / len(study)}


def writer_rate(cells: int = 400, episodes: int = 250) -> dict:
    import numpy as np

    from reformation.studies.study import cell_columns, run_cell
    from reformation.studies.sweep import _Writer

    study = _study(cells // 2, 1, duration=0.05)
    cols = run_cell(study.task(study.cells[0]))
    wide = {k: (np.repeat(v, episodes) if k != "__null__" else v) for k, v in cols.items()}
    tables = [cell_columns(study, c, wide) for c in study.cells]
    with tempfile.TemporaryDirectory() as tmp:
        w = _Writer(Path(tmp), flush_rows=50_000, flush_seconds=1e9)
        t, _ = _timed(lambda: ([w.add(tb) for tb in tables], w.flush()))
    rows = cells * episodes
    return {"rows": rows, "seconds": t, "rate": rows / t, "columns": tables[0].num_columns}


def run(cells_per_law: int = 16, episodes: int = 8) -> str:
    rows, info = throughput(cells_per_law, episodes)
    t_loop = rows[0][1]
    t1 = next(t for name, t, _ in rows if name.startswith("Dask, 1"))
    t2 = next(t for name, t, _ in rows if name.startswith("Dask, 2"))
    lines = [f"Study: paper-linear at full length (150 s, 3,000 steps), laws paper and corrected, "
             f"{info['cells']} cells x {info['episodes']} episodes, `position_std = 0.2`: "
             f"{info['agent_steps']:,} agent-steps.\n",
             "| engine | seconds | agent-steps/s | vs in-process loop | cluster start-up [s] |",
             "|---|---:|---:|---:|---:|"]
    for name, t, start in rows:
        lines.append(f"| {name} | {t:.2f} | {info['agent_steps'] / t:,.0f} | {t_loop / t:.2f}x | "
                     f"{'-' if start is None else f'{start:.2f}'} |")
    lines.append(f"\nDask with 2 workers against 1: **{t1 / t2:.2f}x**.\n")
    o = overhead()
    lines += ["Overhead per task: "
              f"{o['cells']} cells of one 0.05 s episode each; in-process loop {o['loop_ms']:.2f} ms a cell, "
              f"Dask (1 worker, sweep) {o['dask_ms']:.2f} ms a cell: about "
              f"{o['dask_ms'] - o['loop_ms']:.1f} ms of scheduling, transfer and bookkeeping per task.\n"]
    wr = writer_rate()
    lines += [f"Writer alone: {wr['rows']:,} rows ({wr['columns']} columns) into Parquet in {wr['seconds']:.2f} s, "
              f"**{wr['rate']:,.0f} rows/s** (the rows repeat one cell's, so this is the writer's cost, not "
              f"compression's). The study above's dataset: {info['bytes_per_row']:.0f} bytes a row on disk.\n"]
    return f"Measured {time.strftime('%Y-%m-%d')} on {machine()} by `python benchmarks/bench_studies.py`.\n\n" + \
        "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--write", action="store_true", help=f"replace the block between the markers in {DOC}")
    p.add_argument("--cells", type=int, default=16, help="cells per law (default 16)")
    p.add_argument("--episodes", type=int, default=8, help="episodes per cell (default 8)")
    args = p.parse_args()
    text = run(args.cells, args.episodes)
    print(text)
    if args.write:
        write_block(DOC, BEGIN, END, text)


if __name__ == "__main__":
    main()
