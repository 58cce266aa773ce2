"""The interactive report: ``report.html``, one self-contained page for run and comparison folders.

``reformation report DIR [DIR ...]`` (:func:`write_report`) writes one HTML file that needs
nothing else: its script, its style and its figures are inline (figures as ``data:`` URIs),
and its Content-Security-Policy forbids every request, so it opens from ``file://`` on a
machine without internet the same as anywhere.

For a **run folder** (``reformation run``: ``trajectory.npz``, ``metrics.json``,
``scenario.toml``, figures) the page holds a player of the trajectory (play/pause, a scrub
slider, the playback speed, the keyboard: space, arrows, Home, End; hovering an agent shows
its number, its state and its nearest obstacle; links of A up in blue, down dashed red), the
link timeline (links down against time, synced with the player; a click seeks), the metrics
table, the figures and the resolved scenario. For a **comparison folder**
(``reformation compare``: ``comparison.csv``, ``comparison_<metric>.png``): the table
(each column sorts on a click) and the charts.

**Trajectory packing.** The player reads float32 arrays, little-endian, base64 in a JSON
block per run (decoded only when its tab is first shown): positions, obstacles, formation
error, headings where the dynamics has them, the links up and the agents avoiding as bits,
and the clearance per instant. A run is decimated to at most :data:`MAX_FRAMES` instants and
:data:`TRAJECTORY_BYTES` bytes (before base64, 4/3 after), evenly spaced, the first and the
last kept: a 1,100-agent, 30 s swarm run keeps all its 601 recorded instants in about 11 MB
(``docs/report.md`` gives the measured size and opening time). The link timeline is computed
from every recorded step, not the decimated ones.

The page is drawn by its own small canvas player (``report_assets/player.js``, about 30 kB,
no library): see ``docs/report.md`` for why not Bokeh or Plotly.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
import os
from datetime import datetime, timezone
from importlib import resources
from pathlib import Path

import numpy as np

from reformation.config.validation import InputError

__all__ = ["REPORT_NAME", "MAX_FRAMES", "TRAJECTORY_BYTES", "TIMELINE_ROWS", "TIMELINE_POINTS", "folder_kind",
           "frame_indices", "pack_trajectory", "build_report", "write_report"]

#: The file name ``reformation report`` writes (into DIR, with one DIR and no ``--out``).
REPORT_NAME = "report.html"
#: Instants of a trajectory kept in the page, at most.
MAX_FRAMES = 4000
#: Bytes of packed trajectory per run, at most (before base64).
TRAJECTORY_BYTES = 9_000_000
#: Links drawn as rows of the link timeline (those down the longest); the count of links down is drawn always.
TIMELINE_ROWS = 40
#: Points of the "links down" curve of the timeline, at most (max-pooled from every recorded step).
TIMELINE_POINTS = 2000
#: Cells of a metrics list shown whole; a longer one is summarised (count, min, max, mean).
LIST_SHOWN = 12
#: Rows of the per-link events table, at most.
LINK_EVENT_ROWS = 60

#: A run's figures, in page order; any other figure of the folder comes after them.
_FIGURES = ("snapshots", "formation_error", "formation_error_xy", "links", "clearance")
_IMAGE_TYPES = {".png": "image/png", ".svg": "image/svg+xml"}


# --- what a folder is -------------------------------------------------------------------------

def folder_kind(path) -> str:
    """``"run"`` (it holds ``trajectory.npz``) or ``"compare"`` (``comparison.csv``); any other
    path raises :class:`InputError` naming it and what it holds."""
    path = Path(path)
    need = ("DIR must be a folder written by reformation run (with trajectory.npz) or reformation compare "
            "(with comparison.csv)")
    if not path.exists():
        raise InputError(f"{need}; got {str(path)!r}, which does not exist")
    if not path.is_dir():
        raise InputError(f"{need}; got {str(path)!r}, which is not a folder")
    if (path / "comparison.csv").is_file():
        return "compare"
    if (path / "trajectory.npz").is_file():
        return "run"
    if (path / "metrics.json").is_file():
        raise InputError(f"{need}; got {str(path)!r}, which holds metrics.json but no trajectory.npz (a Monte Carlo "
                         f"or a swarm batch keeps no trajectory: 'reformation run {path / 'scenario.toml'}' "
                         "records one)")
    try:
        names = sorted(p.name + ("/" if p.is_dir() else "") for p in path.iterdir())
    except OSError as exc:
        raise InputError(f"{need}; got {str(path)!r}, which cannot be read ({exc.strerror})") from None
    held = ", ".join(repr(n) for n in names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
    raise InputError(f"{need}; got {str(path)!r}, which holds {held or 'nothing'}")


# --- the trajectory, packed -------------------------------------------------------------------

def frame_indices(count: int, frame_bytes: int, *, budget: int = TRAJECTORY_BYTES,
                  max_frames: int = MAX_FRAMES) -> np.ndarray:
    """The recorded indices kept: evenly spaced over ``0 .. count - 1``, the first and the
    last included, at most ``max_frames`` of them and ``budget`` bytes at ``frame_bytes`` each.

    >>> frame_indices(5, 10).tolist(), frame_indices(3001, 10, max_frames=4).tolist()
    ([0, 1, 2, 3, 4], [0, 1000, 2000, 3000])
    """
    if count <= 0:
        return np.zeros(0, int)
    keep = min(count, max_frames, max(2, budget // max(1, frame_bytes)))
    return np.unique(np.round(np.linspace(0, count - 1, keep)).astype(int))


def _b64(array, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(array, dtype=dtype).tobytes()).decode("ascii")


def _bits(mask: np.ndarray) -> str:
    """``(F, K)`` booleans as ``ceil(K / 8)`` bytes per row, bit ``k % 8`` of byte ``k // 8``."""
    return _b64(np.packbits(np.asarray(mask, bool), axis=1, bitorder="little"), "u1")


def _down_intervals(down: np.ndarray, t: np.ndarray) -> list[list[float]]:
    """``[start, end]`` of each stretch where ``down`` (T,) holds; ``end`` is the first instant
    up again (the last instant if it never is)."""
    edges = np.diff(np.concatenate([[0], down.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [[round(float(t[a]), 4), round(float(t[min(b, len(t) - 1)]), 4)] for a, b in zip(starts, ends)]


def _timeline(link_up: np.ndarray, t: np.ndarray, pairs: np.ndarray) -> dict:
    """The link timeline from every recorded step: the links down the longest (rows) and the
    count of links down against time (max-pooled to :data:`TIMELINE_POINTS`)."""
    down = ~link_up
    total = down.sum(axis=0)
    ever = np.flatnonzero(total)
    rows = ever[np.argsort(-total[ever], kind="stable")][:TIMELINE_ROWS]
    rows = np.sort(rows)
    count = down.sum(axis=1)
    T = len(t)
    if T > TIMELINE_POINTS:
        edges = np.linspace(0, T, TIMELINE_POINTS + 1).astype(int)
        ct = t[edges[:-1]]
        count = np.maximum.reduceat(count, edges[:-1])
    else:
        ct = t
    return {"rows": [{"label": f"{pairs[l, 0] + 1}-{pairs[l, 1] + 1}", "down": _down_intervals(down[:, l], t)}
                     for l in rows],
            "everDown": int(len(ever)), "countT": _b64(ct, "<f4"), "count": _b64(count, "<f4"),
            "maxDown": int(count.max()) if len(count) else 0}


def _finite(value):
    return float(value) if value is not None and math.isfinite(value) else None


def pack_trajectory(traj, *, episode: int = 0, protection_radius: float | None = None,
                    collision_radius: float | None = None, budget: int = TRAJECTORY_BYTES,
                    max_frames: int = MAX_FRAMES) -> dict:
    """One episode of ``traj`` (a :class:`~reformation.sim.trajectory.Trajectory` or its
    mapping) as the player reads it: sizes, decimated float32 arrays and bit sets in base64,
    the link timeline. ``frames`` is the number of instants kept, ``recorded`` of those recorded."""
    from reformation.core.links import links_down

    t = np.asarray(traj["t"], float)
    pos = np.asarray(traj["positions"], float)[:, episode]                  # (T, N, 2)
    obs = np.asarray(traj["obstacles"], float)[:, episode]                  # (T, M, 2)
    pairs = np.asarray(traj["link_pairs"], int).reshape(-1, 2)
    up = np.asarray(traj["up"], bool)[:, episode]
    link_up = ~links_down(up, np.asarray(traj["link_of_arc"], int), len(pairs))   # (T, L)
    error = np.asarray(traj["error"], float)[:, episode]
    u_obs = np.asarray(traj["u_obs"], float)[:, episode] if "u_obs" in traj else np.zeros_like(pos)
    headings = np.asarray(traj["headings"], float)[:, episode] if "headings" in traj else None
    T, N, _ = pos.shape
    M, L = obs.shape[1], len(pairs)
    frame_bytes = 4 * (2 * N + 2 * M + N + (N if headings is not None else 0) + 1) + (L + 7) // 8 + (N + 7) // 8
    idx = frame_indices(T, frame_bytes, budget=budget, max_frames=max_frames)
    p, o = pos[idx], obs[idx]
    if M:
        from reformation.core.spatial import nearest_distance

        clearance = nearest_distance(p, o).min(axis=1)
    else:
        clearance = np.full(len(idx), np.inf)
    pts = p.reshape(-1, 2) if not o.size else np.concatenate([p.reshape(-1, 2), o.reshape(-1, 2)])
    pts = pts[np.isfinite(pts).all(axis=1)]
    lo, hi = (pts.min(0), pts.max(0)) if len(pts) else (np.zeros(2), np.ones(2))
    pad = 0.05 * float(np.max(hi - lo)) + (protection_radius or 0.5)
    data = {
        "agents": int(N), "obstacles": int(M), "links": int(L), "leader": int(traj["leader"]),
        "frames": int(len(idx)), "recorded": int(T), "episodes": int(np.asarray(traj["positions"]).shape[1]),
        "duration": float(t[-1] - t[0]) if T else 0.0,
        "bounds": [float(lo[0] - pad), float(hi[0] + pad), float(lo[1] - pad), float(hi[1] + pad)],
        "protectionRadius": _finite(protection_radius), "collisionRadius": _finite(collision_radius),
        "t": _b64(t[idx], "<f4"), "positions": _b64(p, "<f4"), "obstaclePositions": _b64(o, "<f4"),
        "error": _b64(error[idx], "<f4"), "clearance": _b64(np.where(np.isfinite(clearance), clearance, -1.0), "<f4"),
        "pairs": _b64(pairs, "<i4"), "linkUp": _bits(link_up[idx]),
        "avoiding": _bits(np.linalg.norm(u_obs[idx], axis=-1) > 0),
        "headings": _b64(headings[idx], "<f4") if headings is not None else None,
        "timeline": _timeline(link_up, t, pairs),
        "walls": _walls(traj),
    }
    return data


def _walls(traj) -> list[dict]:
    """The walls as the player draws them: each outline (``points``, flat x, y, m) filled
    (polygons, thick walls) or stroked (lines of zero thickness)."""
    from reformation.outputs.frames import wall_outlines, walls_of

    walls = walls_of(traj)
    return [{"points": [round(float(v), 6) for v in ring.reshape(-1)], "fill": bool(solid or thickness > 0)}
            for (_, solid, thickness), ring in zip(walls, wall_outlines(walls))]


# --- the sections ---------------------------------------------------------------------------

def _esc(text) -> str:
    return html.escape(str(text), quote=True)


def _number(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if value is None:
        return "-"
    if isinstance(value, int):
        return f"{value:,}" if abs(value) >= 10_000 else str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f"{value:.4g}"
    return str(value)


def _cell(value) -> str:
    """A metrics value as the text of one table cell."""
    if isinstance(value, list):
        flat = [v for v in value if isinstance(v, (int, float)) and not isinstance(v, bool)]
        if len(value) <= LIST_SHOWN or len(flat) != len(value):
            text = ", ".join(_number(v) if not isinstance(v, (list, dict)) else json.dumps(v) for v in value)
            return text if len(text) <= 300 else text[:300] + " ..."
        a = np.asarray(flat, float)
        return (f"{len(value):,} values: min {_number(float(a.min()))} (#{int(a.argmin()) + 1}), "
                f"max {_number(float(a.max()))} (#{int(a.argmax()) + 1}), mean {_number(float(a.mean()))}")
    if isinstance(value, dict):
        text = json.dumps(value)
        return text if len(text) <= 300 else text[:300] + " ..."
    return _number(value)


def _metrics_table(metrics: dict) -> str:
    rows, events = [], None
    for key, value in metrics.items():
        if key == "link_events" and isinstance(value, dict):
            events = value
            continue
        rows.append(f"<tr><th scope=\"row\">{_esc(key)}</th><td>{_esc(_cell(value))}</td></tr>")
    out = ["<table class=\"metrics\"><thead><tr><th>metric</th><th>value</th></tr></thead><tbody>",
           *rows, "</tbody></table>"]
    if events is not None:
        busy = [(k, v) for k, v in events.items() if isinstance(v, dict) and any(
            (x is True) or (isinstance(x, (int, float)) and not isinstance(x, bool) and x) for x in v.values())]
        cols = list(dict.fromkeys(c for _, v in busy for c in v))
        out.append(f"<h4>Link events: {len(busy)} of {len(events)} links had any</h4>")
        if busy:
            out.append("<table class=\"metrics\"><thead><tr><th>link</th>"
                       + "".join(f"<th>{_esc(c)}</th>" for c in cols) + "</tr></thead><tbody>")
            for k, v in busy[:LINK_EVENT_ROWS]:
                out.append(f"<tr><th scope=\"row\">{_esc(k)}</th>"
                           + "".join(f"<td>{_esc(_number(v.get(c)))}</td>" for c in cols) + "</tr>")
            out.append("</tbody></table>")
            if len(busy) > LINK_EVENT_ROWS:
                out.append(f"<p class=\"note\">and {len(busy) - LINK_EVENT_ROWS:,} more links "
                           "(metrics.json holds them all)</p>")
    return "\n".join(out)


def _read_json(path: Path, what: str) -> dict:
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(f"{what} must be JSON; got {str(path)!r}, which is not ({exc.msg} at line {exc.lineno})") \
            from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise InputError(f"{what} must be a readable file; got {str(path)!r} ({reason})") from None
    if not isinstance(value, dict):
        raise InputError(f"{what} must hold a JSON object; got {str(path)!r}, which holds a {type(value).__name__}")
    return value


def _figures(folder: Path, names: list[str] | None = None) -> list[tuple[str, str]]:
    """(name, data URI) of the folder's figures: PNG, else SVG, of each stem; ``names`` first, in order."""
    stems: dict[str, Path] = {}
    for p in sorted(folder.iterdir()):
        if p.suffix in _IMAGE_TYPES and p.is_file() and not p.name.startswith("."):
            if p.stem not in stems or p.suffix == ".png":
                stems[p.stem] = p
    order = [s for s in (names or []) if s in stems] + [s for s in stems if s not in (names or [])]
    out = []
    for stem in order:
        p = stems[stem]
        try:
            data = p.read_bytes()
        except OSError as exc:
            raise InputError(f"figure {str(p)!r} must be readable ({exc.strerror})") from None
        out.append((p.name, f"data:{_IMAGE_TYPES[p.suffix]};base64,{base64.b64encode(data).decode('ascii')}"))
    return out


def _figure_grid(figures) -> str:
    if not figures:
        return "<p class=\"note\">no figures in this folder</p>"
    return "<div class=\"figures\">" + "".join(
        f"<figure><img alt=\"{_esc(name)}\" src=\"{uri}\"><figcaption>{_esc(name)}</figcaption></figure>"
        for name, uri in figures) + "</div>"


def _load_trajectory(path: Path):
    from reformation.sim.trajectory import Trajectory

    try:
        return Trajectory.load(path)
    except InputError:
        raise
    except Exception as exc:                           # a damaged zip, a truncated array
        raise InputError(f"trajectory file {str(path)!r} must be a trajectory.npz written by reformation run; "
                         f"numpy cannot read it ({type(exc).__name__}: {exc})") from None


def _run_section(folder: Path, k: int) -> tuple[str, str, dict]:
    """(title, HTML, player data) of the run folder ``folder``, section ``k``."""
    from reformation.config.scenario import load_scenario

    traj = _load_trajectory(folder / "trajectory.npz")
    metrics = _read_json(folder / "metrics.json", "metrics.json") if (folder / "metrics.json").is_file() else None
    scenario_path = folder / "scenario.toml"
    scenario_text, protection, collision, title, description = None, None, None, folder.name, ""
    if scenario_path.is_file():
        s = load_scenario(scenario_path)
        scenario_text = scenario_path.read_text(encoding="utf-8")
        protection = s.avoidance.build().protection_radius
        collision = min((o.collision_radius for o in s.obstacles), default=None)
        title, description = s.name, s.description or ""
    elif metrics and isinstance(metrics.get("scenario"), str):
        title = metrics["scenario"]
    data = pack_trajectory(traj, protection_radius=protection, collision_radius=collision)
    data["title"] = title
    law = metrics.get("law") if metrics else None
    kept = (f"all {data['frames']:,} recorded instants" if data["frames"] == data["recorded"] else
            f"{data['frames']:,} of {data['recorded']:,} recorded instants, evenly spaced (the page's size limit)")
    facts = [f"{data['agents']:,} agents", f"{data['obstacles']:,} obstacles", f"{data['links']:,} links of A",
             f"{data['duration']:g} s", kept]
    if law:
        facts.insert(0, f"law {law}")
    if data["episodes"] > 1:
        facts.append(f"episode 1 of {data['episodes']}")
    parts = [f"<h2>{_esc(title)} <span class=\"kind\">run</span></h2>",
             f"<p class=\"source\">{_esc(folder)}</p>"]
    if description:
        parts.append(f"<p>{_esc(description)}</p>")
    parts.append(f"<p class=\"facts\">{_esc(' · '.join(facts))}</p>")
    parts.append(_player_html(k))
    parts.append("<h3>Metrics</h3>")
    parts.append(_metrics_table(metrics) if metrics is not None else "<p class=\"note\">no metrics.json</p>")
    parts.append("<h3>Figures</h3>")
    parts.append(_figure_grid(_figures(folder, list(_FIGURES))))
    parts.append("<h3>Scenario</h3>")
    if scenario_text is not None:
        lines = scenario_text.count("\n")
        parts.append(f"<details class=\"scenario\"{' open' if lines <= 200 else ''}><summary>scenario.toml, the "
                     f"resolved scenario ({lines:,} lines)</summary><pre>{_esc(scenario_text)}</pre></details>")
    else:
        parts.append("<p class=\"note\">no scenario.toml</p>")
    return title, "\n".join(parts), data


def _player_html(k: int) -> str:
    return f"""<div class="player" data-run="{k}">
<div class="stage"><canvas class="view" aria-label="the run, drawn at the current instant"></canvas>
<div class="tip" hidden></div></div>
<div class="controls">
<button type="button" class="play" aria-label="play">&#9654; play</button>
<input type="range" class="scrub" min="0" max="0" step="1" value="0" aria-label="time">
<span class="clock">t = 0.00 s</span>
<label>speed <select class="speed" aria-label="playback speed"></select></label>
</div>
<p class="live"></p>
<p class="legend"><span class="dot leader"></span>leader <span class="dot follower"></span>follower
<span class="ring"></span>avoiding <span class="seg up"></span>link up <span class="seg down"></span>link down
<span class="cross">&#10005;</span>obstacle, its protection radius and track (dotted)</p>
<p class="keys">space: play/pause · &larr; &rarr;: one instant (shift: ten) · Home/End ·
hover an agent for its state</p>
<h3>Link timeline</h3>
<canvas class="timeline" aria-label="links down against time; click to seek"></canvas>
<p class="note timeline-note"></p>
</div>"""


def _csv_rows(path: Path) -> tuple[list[str], list[dict]]:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"comparison.csv must be a readable file; got {str(path)!r} "
                         f"({getattr(exc, 'strerror', None) or exc})") from None
    reader = csv.DictReader(io.StringIO(text))
    header = reader.fieldnames or []
    missing = [c for c in ("scenario", "law") if c not in header]
    if missing:
        raise InputError(f"comparison.csv must have the columns scenario and law; got {str(path)!r}, whose header "
                         f"is {','.join(header)[:200]!r}")
    return header, list(reader)


def _float(text):
    try:
        value = float(text)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _compare_section(folder: Path) -> tuple[str, str]:
    """(title, HTML) of the comparison folder ``folder``."""
    header, rows = _csv_rows(folder / "comparison.csv")
    columns = []                                        # (label, kind, keys): text | number | mean_std
    for h in header:
        if h.endswith("_std") and f"{h[:-4]}_mean" in header:
            continue
        if h.endswith("_mean") and f"{h[:-5]}_std" in header:
            columns.append((h[:-5].replace("_", " "), "mean_std", (h, f"{h[:-5]}_std")))
        elif h in ("scenario", "law", "law_params") or not rows or any(
                _float(r.get(h)) is None and (r.get(h) or "") != "" for r in rows):
            columns.append((h.replace("_", " "), "text", (h,)))
        else:
            columns.append((h.replace("_", " "), "number", (h,)))
    head = "".join(f"<th scope=\"col\" data-type=\"{'text' if kind == 'text' else 'number'}\" tabindex=\"0\" "
                   f"aria-sort=\"none\" title=\"sort by {_esc(label)}\">{_esc(label)}</th>"
                   for label, kind, _ in columns)
    body = []
    for r in rows:
        cells = []
        for _, kind, keys in columns:
            if kind == "text":
                value = r.get(keys[0]) or ""
                wide = " class=\"params\"" if keys[0] == "law_params" else ""
                cells.append(f"<td{wide} data-sort=\"{_esc(value)}\">{_esc(value or '-')}</td>")
                continue
            mean = _float(r.get(keys[0]))
            sort = "" if mean is None else repr(mean)
            if mean is None:
                text = "-"
            elif kind == "mean_std":
                std = _float(r.get(keys[1]))
                text = f"{mean:.3g}" + (f" ± {std:.2g}" if std is not None else "")
            else:
                text = f"{mean:.3g}"
            cells.append(f"<td data-sort=\"{sort}\">{_esc(text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    scenarios = sorted({r.get("scenario", "") for r in rows})
    laws = list(dict.fromkeys(r.get("law", "") for r in rows))
    parts = [f"<h2>{_esc(folder.name)} <span class=\"kind\">comparison</span></h2>",
             f"<p class=\"source\">{_esc(folder)}</p>",
             f"<p class=\"facts\">{_esc(f'{len(rows)} rows · scenarios: ' + ', '.join(scenarios))}"
             f"{_esc(' · laws: ' + ', '.join(laws))}</p>",
             "<h3>Table</h3><p class=\"keys\">click a column to sort by it (again: the other way); mean ± std over "
             "the seeds</p>",
             f"<div class=\"scroll\"><table class=\"comparison sortable\"><thead><tr>{head}</tr></thead><tbody>"
             + "\n".join(body) + "</tbody></table></div>",
             "<h3>Charts</h3>", _figure_grid(_figures(folder))]
    return folder.name, "\n".join(parts)


# --- the page ----------------------------------------------------------------------------------

def _asset(name: str) -> str:
    return resources.files("reformation.outputs").joinpath("report_assets", name).read_text(encoding="utf-8")


def _json_block(value) -> str:
    """JSON safe inside ``<script type="application/json">`` (no ``<``: no ``</script>``, no ``<!--``)."""
    return json.dumps(value, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")


CSP = ("default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; img-src data:; "
       "connect-src 'none'; form-action 'none'; base-uri 'none'")


def _version() -> str:
    """The installed version (from the package metadata: ``import reformation`` here would import every layer)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("reformation")
    except PackageNotFoundError:
        return "(version unknown)"


def _check_folders(dirs) -> tuple[list[Path], list[str]]:
    """The folders and their :func:`folder_kind`; :class:`InputError` for none, a repeated one, or a bad one."""
    folders = [Path(d) for d in dirs]
    if not folders:
        raise InputError("DIR must name at least one run or comparison folder; got none")
    seen = {}
    for f in folders:
        key = os.path.realpath(f)
        if key in seen:
            raise InputError(f"DIR names must differ; got {str(seen[key])!r} and {str(f)!r}, the same folder")
        seen[key] = f
    return folders, [folder_kind(f) for f in folders]


def build_report(dirs) -> str:
    """The HTML text of the report of ``dirs`` (run or comparison folders, :func:`folder_kind`),
    one section each, in that order."""
    folders, kinds = _check_folders(dirs)               # every folder checked before any is read
    sections, blocks, tabs = [], [], []
    for k, (folder, kind) in enumerate(zip(folders, kinds)):
        if kind == "run":
            title, body, data = _run_section(folder, k)
            blocks.append(f"<script type=\"application/json\" id=\"run-data-{k}\">{_json_block(data)}</script>")
        else:
            title, body = _compare_section(folder)
        tabs.append(f"<button type=\"button\" class=\"tab\" data-section=\"{k}\" role=\"tab\">{_esc(title)} "
                    f"<span class=\"kind\">{'run' if kind == 'run' else 'comparison'}</span></button>")
        sections.append(f"<section class=\"report-section\" id=\"section-{k}\" data-kind=\"{kind}\" "
                        f"data-section=\"{k}\"{' hidden' if k else ''}>\n{body}\n</section>")
    names = ", ".join(f.name for f in folders)
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    nav = f"<nav class=\"tabs\" role=\"tablist\">{''.join(tabs)}</nav>" if len(folders) > 1 else ""
    return "\n".join([
        "<!DOCTYPE html>",
        "<html lang=\"en\"><head><meta charset=\"utf-8\">",
        f"<meta http-equiv=\"Content-Security-Policy\" content=\"{CSP}\">",
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">",
        "<link rel=\"icon\" href=\"data:,\">",
        f"<title>reformation report: {_esc(names)}</title>",
        f"<style>\n{_asset('report.css')}\n</style>",
        "</head><body>",
        f"<header><h1>reformation report</h1><p class=\"source\">{_esc(names)} · reformation {_esc(_version())} · "
        f"{stamp}</p>{nav}</header>",
        "<main>", *sections, "</main>",
        *blocks,
        f"<script>\n{_asset('player.js')}\n</script>",
        "</body></html>\n",
    ])


def write_report(dirs, out=None) -> Path:
    """Write the report of ``dirs`` to ``out`` (default: ``DIR/report.html`` for one DIR,
    ``report.html`` in the current folder for several), through a temporary file renamed into
    place; returns the path."""
    from reformation.core.files import atomic_write_bytes

    dirs, _ = _check_folders(dirs)
    if out is None:
        out = dirs[0] / REPORT_NAME if len(dirs) == 1 else Path(REPORT_NAME)
    out = Path(out)
    if str(out) in ("", "."):
        raise InputError(f"--out must name a file; got {str(out)!r}")
    if out.is_dir():
        raise InputError(f"--out must name a file, not a folder; got {str(out)!r}, a folder")
    parent = out.parent
    if not parent.is_dir():
        raise InputError(f"--out must be a file in an existing folder; got {str(out)!r} "
                         f"({str(parent)!r} {'is not a folder' if parent.exists() else 'does not exist'})")
    text = build_report(dirs)                            # every input read before anything is written
    try:
        atomic_write_bytes(out, text.encode("utf-8"))
    except OSError as exc:
        raise InputError(f"--out must be a file reformation can write; got {str(out)!r} ({exc.strerror or exc})") \
            from None
    return out
