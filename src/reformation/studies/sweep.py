"""Run a study into a Parquet dataset: resumable, one cell per Dask task, rows streamed to disk.

``sweep(study, out)`` writes the folder ``out``:

* ``study.toml``: the resolved study (``scenario`` points at the copy beside it), with its
  fingerprint in the header;
* ``scenario.toml``: the resolved base scenario;
* ``results.parquet/``: a Parquet dataset, files ``part-NNNNN.parquet``, one row per
  episode (columns: ``cell``, ``law``, ``episode``, a column per design key, a column per
  scalar metric, ``wall_time``). pandas (``pandas.read_parquet(out / "results.parquet")``),
  polars (``polars.read_parquet(f"{out}/results.parquet/*.parquet")``), pyarrow and DuckDB
  read it directly.

Rows are written as cells finish, a few seconds' worth at a time, each file whole or not
at all (a temporary name, then a rename), so an interrupted sweep leaves only complete
cells. Run again, it skips the cells already in the dataset; every cell is written once
(a cell finished twice, as when a worker dies after finishing, is dropped the second
time). A different study under the same folder is refused; ``force=True`` starts over.
"""

from __future__ import annotations

import os
import re
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from reformation.config.validation import InputError

__all__ = ["sweep", "SweepReport", "read_results", "done_cells", "SWEEP_FILES", "RESULTS"]

#: The dataset folder inside a sweep's folder.
RESULTS = "results.parquet"
#: The files a sweep (and ``summarize``) writes in its folder; anything else there is not ours.
SWEEP_FILES = re.compile(r"study\.toml|scenario\.toml|summary\.(?:md|csv)|summary_[A-Za-z0-9_]+\.(?:png|pdf|svg)"
                         r"|\.sweep\.lock|\..+\.tmp")
_PART = re.compile(r"part-(\d{5,})\.parquet")
_FINGERPRINT = re.compile(r"^# fingerprint: (sha256:[0-9a-f]{64})$", re.M)


@dataclass(frozen=True)
class SweepReport:
    """What a :func:`sweep` did: cells in the study, already done before it, run by it, rows
    written, seconds, and where."""

    cells: int
    skipped: int
    ran: int
    rows: int
    seconds: float
    path: Path

    @property
    def complete(self) -> bool:
        return self.skipped + self.ran == self.cells


def _check_folder(out: Path) -> None:
    from reformation.outputs.save import check_folder_path

    check_folder_path(out, "--out")
    if not out.is_dir():
        return
    foreign = sorted(e.name + ("/" if e.is_dir() else "") for e in os.scandir(out)
                     if not (e.name == RESULTS and e.is_dir()) and not (e.is_file() and SWEEP_FILES.fullmatch(e.name)))
    if foreign:
        more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
        raise InputError(f"--out must be a new or empty folder, or one a sweep wrote; got {str(out)!r}, which holds "
                         f"{', '.join(map(repr, foreign[:3]))}{more}")
    results = out / RESULTS
    if results.is_dir():
        odd = sorted(e.name for e in os.scandir(results) if not (_PART.fullmatch(e.name) or e.name.startswith(".")))
        if odd:
            raise InputError(f"--out {str(out)!r}: {RESULTS}/ holds files a sweep did not write: "
                             f"{', '.join(map(repr, odd[:3]))}")


def _old_fingerprint(out: Path) -> str | None:
    path = out / "study.toml"
    if not path.is_file():
        return None
    m = _FINGERPRINT.search(path.read_text(encoding="utf-8", errors="replace"))
    return m.group(1) if m else "unknown"


def _difference(study, out: Path) -> str:
    """What differs between ``study`` and the one in ``out`` (best effort, for the message)."""
    from reformation.studies.study import load_study

    try:
        old = load_study(out / "study.toml")
    except InputError:
        return "its study.toml cannot be read"
    for name in ("laws", "episodes", "seed", "randomization", "grid", "sample"):
        a, b = getattr(old, name), getattr(study, name)
        if a != b:
            return f"{name} {_short(a)} there, {_short(b)} here"
    if old.fingerprint != study.fingerprint:
        return "the scenario differs"
    return "its files differ"


def _short(v) -> str:
    text = repr(list(v) if isinstance(v, tuple) else v)
    return text if len(text) <= 60 else text[:57] + "..."


def _part_files(results: Path) -> list[Path]:
    if not results.is_dir():
        return []
    return sorted(p for p in results.iterdir() if _PART.fullmatch(p.name))


def done_cells(out) -> dict[int, int]:
    """``{cell: rows}`` of the cells in ``out``'s dataset (a sweep's folder)."""
    import pyarrow.parquet as pq

    counts: dict[int, int] = {}
    for part in _part_files(Path(out) / RESULTS):
        for c in pq.read_table(part, columns=["cell"]).column("cell").to_pylist():
            counts[c] = counts.get(c, 0) + 1
    return counts


def read_results(out):
    """The dataset of a sweep's folder as one :class:`pyarrow.Table`, sorted by cell and episode."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = _part_files(Path(out) / RESULTS)
    if not parts:
        raise InputError(f"DIR must be a folder a sweep wrote rows to; got {str(out)!r}, which has no "
                         f"{RESULTS}/part-*.parquet")
    table = pa.concat_tables([pq.read_table(p) for p in parts], promote_options="default")
    return table.sort_by([("cell", "ascending"), ("episode", "ascending")])


class _Writer:
    """Buffered rows, flushed to a new part file (written whole, then renamed)."""

    def __init__(self, results: Path, flush_rows: int, flush_seconds: float):
        self.results = results
        self.flush_rows = flush_rows
        self.flush_seconds = flush_seconds
        self.buffer: list = []
        self.rows = 0
        self.buffered = 0
        self.last = time.monotonic()
        parts = _part_files(results)
        self.next = 1 + max((int(_PART.fullmatch(p.name).group(1)) for p in parts), default=0)

    def add(self, table) -> None:
        self.buffer.append(table)
        self.buffered += table.num_rows
        if self.buffered >= self.flush_rows or time.monotonic() - self.last >= self.flush_seconds:
            self.flush()

    def flush(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.last = time.monotonic()
        if not self.buffer:
            return
        table = pa.concat_tables(self.buffer, promote_options="default")
        self.results.mkdir(exist_ok=True)
        path = self.results / f"part-{self.next:05d}.parquet"
        tmp = self.results / f".{path.name}.{os.getpid()}.tmp"
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        self.next += 1
        self.rows += table.num_rows
        self.buffer, self.buffered = [], 0


class _Lock:
    """An exclusive lock on the folder (one sweep at a time), released when the process ends."""

    def __init__(self, out: Path):
        self.path = out / ".sweep.lock"
        self.fh = None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:                       # no fcntl (Windows): no lock
            return self
        self.fh = open(self.path, "a")
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.fh.close()
            raise InputError(f"--out {str(self.path.parent)!r} is in use by another sweep; wait for it or "
                             "choose another folder") from None
        return self

    def __exit__(self, *exc):
        if self.fh is not None:           # the file stays: unlinking it would let two later sweeps lock two files
            self.fh.close()


def _prepare(study, out: Path, force: bool) -> None:
    from reformation.core.files import atomic_write_bytes
    from reformation.outputs.save import scenario_toml
    from reformation.studies.study import study_toml

    old = _old_fingerprint(out)
    if old is not None and old != study.fingerprint:
        if not force:
            raise InputError(f"--out {str(out)!r} holds a different study ({_difference(study, out)}); rerun "
                             "with --force to start over, or choose another --out")
    if force or (old is None and (out / RESULTS).exists()):
        shutil.rmtree(out / RESULTS, ignore_errors=True)
        for name in os.listdir(out):
            if SWEEP_FILES.fullmatch(name) and name != ".sweep.lock":
                (out / name).unlink(missing_ok=True)
    if old != study.fingerprint or force:
        atomic_write_bytes(out / "scenario.toml", scenario_toml(study.scenario).encode())
        atomic_write_bytes(out / "study.toml", study_toml(study).encode())
    for tmp in (out / RESULTS).glob(".*.tmp") if (out / RESULTS).is_dir() else ():
        tmp.unlink(missing_ok=True)               # a killed writer's leftover


def sweep(study, out, *, workers: int | None = None, scheduler: str | None = None, client=None,
          force: bool = False, progress: bool = False, on_cell=None, flush_rows: int = 50_000,
          flush_seconds: float = 2.0) -> SweepReport:
    """Run the cells of ``study`` not yet in ``out`` and write their rows there.

    Parameters
    ----------
    study : Study or str or Path
        A resolved :class:`~reformation.studies.study.Study`, or a study file.
    out : str or Path
        The sweep's folder (new, empty, or one a sweep wrote).
    workers : int, optional
        Worker processes of a new local Dask cluster (default: the CPUs); ``0``: run every
        cell in this process, without Dask.
    scheduler : str, optional
        Address (or scheduler file) of a running Dask cluster to use instead.
    client : dask.distributed.Client, optional
        A client to use as it is (``workers`` and ``scheduler`` left out).
    force : bool
        Start over when ``out`` holds a different study (its sweep files are removed).
    progress : bool
        A progress bar on stderr: cells done, rate, time left.
    on_cell : callable, optional
        ``on_cell(cell_index)`` after each cell's rows are buffered.
    flush_rows, flush_seconds : int, float
        Write the buffered rows once this many are waiting or this long has passed.

    Returns
    -------
    SweepReport
    """
    from contextlib import nullcontext

    from reformation.studies.engine import cluster, unordered
    from reformation.studies.study import Study, cell_columns, load_study, run_cell

    if not isinstance(study, Study):
        study = load_study(study)
    if str(out) == "":
        raise InputError("--out must name a folder; got ''")
    out = Path(out)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise InputError(f"workers must be an integer >= 0 (0: in this process); got {workers!r}")
    if sum(x is not None for x in (scheduler, client)) + (workers is not None and (scheduler or client) is not None) > 1:
        raise InputError("give one of workers, scheduler and client")
    _check_folder(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with _Lock(out):
        _prepare(study, out, force)
        done = done_cells(out)
        bad = {c: n for c, n in done.items() if n != study.episodes or c >= len(study)}
        if bad:
            c, n = next(iter(bad.items()))
            raise InputError(f"--out {str(out)!r}: {RESULTS} holds {n} rows of cell {c}, not {study.episodes}; "
                             "rerun with --force to start over")
        todo = [c for c in study.cells if c.index not in done]
        writer = _Writer(out / RESULTS, flush_rows, flush_seconds)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(study), initial=len(done), unit="cell", desc="sweep", dynamic_ncols=True)
        if client is not None:
            ctx = nullcontext(client)
        elif workers == 0 or not todo:
            ctx = nullcontext(None)
        else:
            ctx = cluster(workers, scheduler)
        ran = 0
        try:
            with ctx as c:
                tag = study.fingerprint[7:19]
                seen = set()
                for i, cols in unordered(run_cell, [study.task(cell) for cell in todo], c,
                                         key=lambda i: f"reformation-cell-{tag}-{todo[i].index}"):
                    cell = todo[i]
                    if cell.index in seen:                 # finished twice: written once
                        continue
                    seen.add(cell.index)
                    writer.add(cell_columns(study, cell, cols))
                    ran += 1
                    if bar is not None:
                        bar.update(1)
                    if on_cell is not None:
                        on_cell(cell.index)
        finally:
            writer.flush()                             # the complete cells, also on Ctrl-C
            if bar is not None:
                bar.close()
    return SweepReport(cells=len(study), skipped=len(done), ran=ran, rows=writer.rows,
                       seconds=time.perf_counter() - t0, path=out)
