"""Writing a run to disk: ``metrics.json``, ``trajectory.npz``, ``scenario.toml``.

Every file is written to a temporary file in the same folder and renamed into place,
so an interrupted run never leaves a half-written file.

A command's folder is written whole or not at all (:class:`OutputFolder`): its files go
to a staging folder, ``.NAME.partial-PID``, which is moved into place once every file is
written, or removed on any error or interrupt. An existing folder is replaced only if it
is empty or reformation wrote it (it holds ``metrics.json`` or ``comparison.md`` and
nothing but the files reformation writes, :func:`is_output_file`); its old files are then
removed, so the folder holds only the new run's. Any other folder is refused, and
nothing in it is touched.

``scenario.toml`` is the resolved scenario in a compact layout (:func:`scenario_toml`):
an array of points or arcs is one row per item, not one number per line.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
from contextlib import contextmanager
from pathlib import Path

from reformation.config.scenario import scenario_to_dict
from reformation.config.validation import InputError
from reformation.core.files import atomic_write_bytes, toml_text

__all__ = ["atomic_write_bytes", "save_run", "scenario_toml", "toml_text", "OutputFolder", "OUTPUT_FILES",
           "is_output_file", "check_folder_path"]

#: The names reformation writes into an output folder: a run's files and figures, a
#: comparison's tables (and its bar charts, ``comparison_<metric>.png``).
OUTPUT_FILES = frozenset({
    "metrics.json", "trajectory.npz", "scenario.toml",
    "snapshots.png", "formation_error.png", "links.png", "clearance.png",
    "comparison.md", "comparison.csv", "episodes.parquet", "animation.mp4", "animation.gif", "report.html",
})
#: One of these marks a folder as reformation's.
MARKER_FILES = ("metrics.json", "comparison.md")
_OTHER_OUTPUT = re.compile(r"comparison_[A-Za-z0-9_]+\.png"                   # compare's bar charts
                           r"|\.(?:%s)\..+\.tmp" % "|".join(re.escape(n) for n in sorted(OUTPUT_FILES))
                           + r"|\.comparison_[A-Za-z0-9_]+\.png\..+\.tmp")    # a killed write's temporary file
_FIGURE_VARIANT = re.compile(r"(?:snapshots|formation_error|formation_error_xy|links|clearance)\.(?:png|pdf|svg)")
_STAGING = re.compile(r"\..*\.partial-\d+(?:-\d+)?")
_ANIMATION_TMP = re.compile(r"\.animation\.partial-\d+\.(?:mp4|gif)")   # a killed animation's temporary file


def is_output_file(name: str) -> bool:
    """Whether ``name`` is a file reformation writes into an output folder."""
    return (name in OUTPUT_FILES or bool(_OTHER_OUTPUT.fullmatch(name)) or bool(_ANIMATION_TMP.fullmatch(name))
            or bool(_FIGURE_VARIANT.fullmatch(name)) or bool(re.fullmatch(r"\.(?:%s)\..+\.tmp" % _FIGURE_VARIANT.pattern,
                                                                      name)))


def save_run(result, out_dir: Path, *, extra_metrics: dict | None = None) -> dict:
    """Write metrics, trajectory and resolved scenario of ``result`` to ``out_dir``.

    ``out_dir`` is created if missing; an existing file there raises :class:`InputError`.
    The files are written straight into ``out_dir``; :class:`OutputFolder` makes the
    whole folder appear at once.
    """
    out_dir = Path(out_dir)
    check_folder_path(out_dir, "out_dir")
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = {"scenario": result.scenario.name, "law": result.scenario.avoidance.law, **result.metrics}
    if extra_metrics:
        metrics.update(extra_metrics)
    if result.trajectory:
        result.trajectory.save(out_dir / "trajectory.npz")
    atomic_write_bytes(out_dir / "scenario.toml", scenario_toml(result.scenario).encode())
    atomic_write_bytes(out_dir / "metrics.json", (json.dumps(metrics, indent=2) + "\n").encode())
    return metrics


# --- the resolved scenario, compact -----------------------------------------------------------

def scenario_toml(scenario) -> str:
    """The resolved scenario as TOML (what :func:`reformation.config.scenario.dumps` holds),
    laid out by :func:`reformation.core.files.toml_text` (a point or an arc per line, ``None``
    fields left out): it reads back to the same scenario."""
    return toml_text(scenario_to_dict(scenario))


# --- output folders, whole or not at all -------------------------------------------------------

def _names(items, limit: int = 3) -> str:
    items = sorted(items)
    shown = ", ".join(repr(n + "/" if is_dir else n) for n, is_dir in items[:limit])
    return shown + (f" and {len(items) - limit} more" if len(items) > limit else "")


def check_folder_path(path: Path, option: str) -> None:
    """``path`` is a folder or can become one: neither it nor a folder above it is a file."""
    if os.path.lexists(path) and not path.is_dir():
        what = "a file" if path.is_file() else "a broken link" if path.is_symlink() and not path.exists() else "not a folder"
        raise InputError(f"{option} must be a folder; got {str(path)!r}, {what}")
    if not os.path.lexists(path):
        for parent in path.parents:
            if os.path.lexists(parent):
                if not parent.is_dir():
                    raise InputError(f"{option} must be a folder; got {str(path)!r}, inside the file {str(parent)!r}")
                break


@contextmanager
def _signals_held():
    """SIGINT and SIGTERM held back (delivered on leaving): a few renames finish as one."""
    held = {signal.SIGINT, signal.SIGTERM}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    except (AttributeError, ValueError, OSError):           # no pthread_sigmask (Windows)
        old = None
    try:
        yield
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


class OutputFolder:
    """An output folder written whole or not at all.

    ``OutputFolder(path)`` checks ``path`` (:class:`InputError`: a file, inside a file, or
    a folder reformation did not write); :meth:`open` creates the staging folder (and any
    missing folder above ``path``) and returns it: write every file there; :meth:`commit`
    moves them into place; :meth:`discard` removes the staging folder and the folders
    :meth:`open` created. As a context manager: open on entry, commit on success, discard
    on any exception (``KeyboardInterrupt`` included).

    The staging folder is ``.NAME.partial-PID`` beside ``path``, or inside ``path`` when it
    exists (then the files are moved one by one, within one file system, and the old
    files reformation wrote that the new run did not write are removed).

    Parameters
    ----------
    path : str or Path
        The folder.
    option : str
        How messages name it (``--out`` on the command line).
    """

    def __init__(self, path, *, option: str = "out_dir"):
        if str(path) == "":
            raise InputError(f"{option} must name a folder; got ''")
        self.path = Path(path)
        self.option = option
        self._abs = Path(os.path.abspath(self.path))
        self.stage: Path | None = None
        self._made: list[Path] = []
        self.committed = False
        self.check()

    def __repr__(self) -> str:
        return f"OutputFolder({str(self.path)!r})"

    def check(self) -> None:
        """Refuse a path that is (or lies inside) a file, or a folder reformation did not write."""
        check_folder_path(self.path, self.option)
        if self._abs.is_dir():
            self._old_outputs()

    def _old_outputs(self) -> list[str]:
        """The files of a previous output in the existing folder (what :meth:`commit` may
        replace); :class:`InputError` if the folder holds anything else."""
        try:
            with os.scandir(self._abs) as it:
                found = [(e.name, e.is_dir(follow_symlinks=False)) for e in it]
        except OSError as exc:
            raise InputError(f"{self.option} must be a folder reformation can read; got {str(self.path)!r} "
                             f"({exc.strerror})") from None
        found = [(n, d) for n, d in found if not (d and _STAGING.fullmatch(n))]   # staging folders: never ours to judge
        if not found:
            return []
        names = {n for n, d in found if not d}
        if not any(m in names for m in MARKER_FILES):
            raise InputError(f"{self.option} must be a new or empty folder, or one reformation wrote; got "
                             f"{str(self.path)!r}, which holds {_names(found)} (and no {' or '.join(MARKER_FILES)})")
        foreign = [(n, d) for n, d in found if d or not is_output_file(n)]
        if foreign:
            raise InputError(f"{self.option} must hold only files reformation wrote, to be replaced; got "
                             f"{str(self.path)!r}, which also holds {_names(foreign)}")
        return sorted(names)

    def open(self) -> Path:
        """Create the staging folder; :class:`InputError` if it cannot be created."""
        if self.stage is not None:
            return self.stage
        target = self._abs
        base = target if target.is_dir() else target.parent
        try:
            missing = []
            for p in [base, *base.parents]:
                if os.path.lexists(p):
                    break
                missing.append(p)
            for p in reversed(missing):
                p.mkdir()
                self._made.append(p)
            for k in range(100):
                stage = base / f".{target.name or 'out'}.partial-{os.getpid()}{'' if k == 0 else f'-{k}'}"
                try:
                    stage.mkdir()
                except FileExistsError:
                    continue
                self.stage = stage
                break
            else:
                raise FileExistsError(17, "staging folders exist", str(base))
        except OSError as exc:
            self.discard()
            raise InputError(f"{self.option} must be a folder reformation can write; got {str(self.path)!r} "
                             f"({exc.strerror or exc})") from None
        return self.stage

    def commit(self) -> None:
        """Move the staged files into place (the folder appears whole)."""
        if self.committed:
            return
        if self.stage is None:
            raise RuntimeError("OutputFolder.commit before open")
        target, stage = self._abs, self.stage
        try:
            with _signals_held():
                if not os.path.lexists(target):
                    os.rename(stage, target)
                else:
                    check_folder_path(self.path, self.option)   # still a folder, and still ours to replace
                    old = self._old_outputs()
                    new = os.listdir(stage)
                    for name in new:
                        os.replace(stage / name, target / name)
                    for name in set(old) - set(new):
                        (target / name).unlink(missing_ok=True)
                    os.rmdir(stage)
                self.stage = None
                self._made = []
                self.committed = True
        except OSError as exc:
            self.discard()
            raise InputError(f"{self.option} must be a folder reformation can write; got {str(self.path)!r} "
                             f"({exc.strerror or exc})") from None
        except BaseException:
            self.discard()
            raise

    def discard(self) -> None:
        """Remove the staging folder and the folders :meth:`open` created (if still empty)."""
        with _signals_held():
            if self.stage is not None:
                shutil.rmtree(self.stage, ignore_errors=True)
                self.stage = None
            for p in reversed(self._made):
                try:
                    p.rmdir()
                except OSError:
                    break
            self._made = []

    def __enter__(self) -> Path:
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
        return False
