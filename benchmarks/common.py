"""Timing helpers shared by the benchmark scripts (plain Python, no test runner)."""

from __future__ import annotations

import platform
import statistics
import time
import tracemalloc

import numpy as np


def median_time(fn, *, repeat: int = 5, number: int = 1) -> float:
    """Median wall time of ``fn()`` in seconds over ``repeat`` runs of ``number`` calls."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return statistics.median(times)


def peak_memory_mb(fn) -> float:
    """Peak Python-allocated memory (tracemalloc, NumPy buffers included) of one ``fn()``."""
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def fit_exponent(ns, ts) -> float:
    """Slope of log t against log n (least squares)."""
    return float(np.polyfit(np.log(ns), np.log(ts), 1)[0])


def machine() -> str:
    import os

    import scipy

    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, NumPy {np.__version__}, SciPy {scipy.__version__}")


def table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def write_block(doc, begin: str, end: str, text: str, *, heading: str | None = None) -> None:
    """Replace what lies between the markers ``begin`` and ``end`` in the file ``doc`` with
    ``text`` (the markers stay); without them, append the block (under ``heading`` if given)."""
    import re
    from pathlib import Path

    doc = Path(doc)
    content = doc.read_text()
    block = f"{begin}\n{text.rstrip(chr(10))}\n{end}"
    new, n = re.subn(re.escape(begin) + r".*?" + re.escape(end), lambda m: block, content, flags=re.S)
    if n != 1:
        if heading is None:
            raise SystemExit(f"{doc}: markers {begin} ... {end} not found")
        new = content.rstrip("\n") + f"\n\n{heading}\n\n{block}\n"
    doc.write_text(new)


def bench_main(run, doc, begin: str, end: str, description: str) -> None:
    """The command line of a benchmark that fills a marked block of a doc: print ``run()``'s
    Markdown; with ``--write``, put it between the markers ``begin`` and ``end`` of ``doc``."""
    import argparse

    p = argparse.ArgumentParser(description=description)
    p.add_argument("--write", action="store_true", help=f"replace the block between the markers in {doc}")
    args = p.parse_args()
    text = run()
    print(text)
    if args.write:
        write_block(doc, begin, end, text)
