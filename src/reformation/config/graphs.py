"""Graph files: adjacency matrices, edge lists, adjacency lists, GraphML and GML.

:func:`read_graph` reads a communication graph from a file and :func:`graph_from_networkx`
takes a :class:`networkx.Graph` or :class:`networkx.DiGraph`; both return a :class:`Graph`
(agents 0-based inside, numbered from 1 in every message).

Conventions
-----------
The adjacency matrix ``A`` has ``a_ij = 1`` when agent ``j`` sends to agent ``i`` (the arc
``j -> i``): a *row* lists what an agent hears. Every other format lists arcs the way
networkx does, **sender first**: the edge-list line ``u v`` means *u sends to v*, the arc
``u -> v``, which is the entry ``a_vu = 1`` (the opposite order of ``a_ij``).

Formats (``format=``, else from the extension, else from the content)
--------------------------------------------------------------------
``matrix`` (``.txt``, ``.csv``, ``.mat``, ``.adj``, no extension)
    Rows of 0/1 separated by spaces or commas; ``#`` starts a comment.
``edgelist`` (``.edges``, ``.edgelist``, ``.el``)
    One arc ``u v`` per line (u sends to v), agents numbered from 1; an optional third column
    is a weight, which must be 1 (a networkx attribute dict such as ``{}`` or
    ``{'weight': 1}``, as ``networkx.write_edgelist`` writes, is read the same way). ``N`` is
    the largest agent number, or the header ``# agents: N`` (for isolated agents). A repeated
    line is one arc (merged). A two-way link is two lines, ``u v`` and ``v u``.
``adjlist`` (``.adjlist``)
    ``u v1 v2 ...`` per line: u sends to each v (networkx's adjlist, 1-based integers); a line
    ``u`` alone declares agent u; ``# agents: N`` as in an edge list.
``graphml`` (``.graphml``), ``gml`` (``.gml``)
    Read by ``networkx.read_graphml`` / ``networkx.read_gml``, then as
    :func:`graph_from_networkx` takes a graph (a GML node is named by its ``label`` when
    every node has a distinct one, else by its ``id``).

A file whose extension says nothing else (``.txt``, ``.csv``, none, ...) and whose content
starts with ``<?xml`` or ``<graphml`` is read as GraphML, one starting with ``graph [`` as GML.

Every refusal is an :class:`~reformation.config.validation.InputError` of one line naming the
file, the line (from 1) and the agents (from 1), the constraint and the value, e.g.
``g.edges line 3: agent numbers must be integers >= 1; got '0'``. Weighted graphs (a weight
other than 1), self loops and parallel edges of a multigraph are refused, never clamped.

Examples
--------
>>> import networkx as nx
>>> g = graph_from_networkx(nx.DiGraph([(1, 2), (2, 3)]))      # 1 sends to 2, 2 to 3
>>> g.n, g.arcs.tolist()                                        # rows (receiver, sender), 0-based
(3, [[1, 0], [2, 1]])
>>> g.dense().tolist()                                          # a_21 = a_32 = 1
[[0, 0, 0], [1, 0, 0], [0, 1, 0]]
>>> graph_from_networkx(nx.Graph([("a", "b")])).arcs.tolist()   # undirected: both arcs
[[0, 1], [1, 0]]
"""

from __future__ import annotations

import ast
import io
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reformation.config.validation import InputError, suggest

__all__ = ["Graph", "read_graph", "graph_from_networkx", "sniff_format", "FORMATS", "EXTENSIONS", "MAX_AGENTS", "MATRIX_MAX_AGENTS"]

#: The formats :func:`read_graph` reads.
FORMATS = ("matrix", "edgelist", "adjlist", "graphml", "gml")

#: File extensions and the format each one means. A matrix extension (or none) does not
#: decide: the content is sniffed for GraphML and GML first (:func:`sniff_format`).
EXTENSIONS = {
    ".txt": "matrix", ".csv": "matrix", ".mat": "matrix", ".adj": "matrix", "": "matrix",
    ".edges": "edgelist", ".edgelist": "edgelist", ".el": "edgelist",
    ".adjlist": "adjlist",
    ".graphml": "graphml",
    ".gml": "gml",
}

_TITLE = {"matrix": "adjacency matrix", "edgelist": "edge list", "adjlist": "adjacency list",
          "graphml": "GraphML", "gml": "GML"}
_HEADER = re.compile(r"#\s*agents\s*:(.*)", re.IGNORECASE)
_AGENT = re.compile(r"[0-9]+")

#: The most agents a graph may have: the analysis works on the dense ``N x N`` matrix, and a
#: larger number is far more often a typo (``1 20000000``) than a formation.
MAX_AGENTS = 1_000_000
#: The widest 0/1 matrix file read (a matrix of N agents is N^2 entries; use an edge list above).
MATRIX_MAX_AGENTS = 10_000


@dataclass(frozen=True, eq=False)
class Graph:
    """A communication graph: ``n`` agents and the arcs between them.

    Attributes
    ----------
    n : int
        Number of agents (``>= 1``).
    arcs : numpy.ndarray of int64, shape (M, 2)
        One row ``(i, j)`` per arc ``j -> i`` (agent ``j`` sends to agent ``i``; the matrix
        entry ``a_ij = 1``), 0-based, sorted, unique, read-only.
    label : str
        Where the graph came from (the file name as given), for reports and messages.
    names : tuple of str, optional
        The original node label of agents ``1..n`` when the graph's nodes were not already the
        agent numbers ``1..n`` (GraphML, GML, networkx); ``None`` otherwise.
    """

    n: int
    arcs: np.ndarray
    label: str = "graph"
    names: tuple[str, ...] | None = None

    def __post_init__(self):
        n = self.n
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise InputError(f"{self.label}: a graph must have at least one agent; got n = {n!r}")
        if n > MAX_AGENTS:
            raise InputError(f"{self.label}: a graph may have at most {MAX_AGENTS} agents; got {n}")
        try:
            arcs = np.asarray(self.arcs, dtype=np.int64)
            arcs = arcs if arcs.size else np.zeros((0, 2), np.int64)
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"{self.label}: arcs must be pairs of agent indices, shape (M, 2); "
                             f"got {type(self.arcs).__name__}") from None
        if arcs.ndim != 2 or arcs.shape[1] != 2:
            raise InputError(f"{self.label}: arcs must be pairs of agent indices, shape (M, 2); got shape {arcs.shape}")
        bad = arcs[(arcs < 0) | (arcs >= n)]
        if bad.size:
            raise InputError(f"{self.label}: arcs must join agents 1..{n} (0-based: 0..{n - 1}); "
                             f"got agent {int(bad[0]) + 1}")
        loops = arcs[arcs[:, 0] == arcs[:, 1]]
        if loops.size:
            raise InputError(f"{self.label}: an agent cannot send to itself (no self loops); got agent {int(loops[0, 0]) + 1}")
        arcs = np.unique(arcs, axis=0) if arcs.size else arcs
        arcs.setflags(write=False)
        object.__setattr__(self, "n", int(n))
        object.__setattr__(self, "arcs", arcs)
        if self.names is not None and len(self.names) != n:
            raise InputError(f"{self.label}: names must name the {n} agents; got {len(self.names)} names")

    def dense(self) -> np.ndarray:
        """The ``n x n`` adjacency matrix (``int8``, ``a_ij = 1`` when j sends to i)."""
        A = np.zeros((self.n, self.n), dtype=np.int8)
        A[self.arcs[:, 0], self.arcs[:, 1]] = 1
        return A

    def __repr__(self) -> str:
        return f"Graph(n={self.n}, arcs={len(self.arcs)} arcs, label={self.label!r})"


# --- reading ------------------------------------------------------------------------------

def read_graph(path, format: str | None = None) -> Graph:
    """Read the communication graph in ``path``.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    format : {"matrix", "edgelist", "adjlist", "graphml", "gml"}, optional
        Default: from the extension (:data:`EXTENSIONS`); a file with a matrix extension or
        none is read as GraphML or GML when its content starts like one
        (:func:`sniff_format`), else as a matrix.

    Returns
    -------
    Graph
        Labelled with ``path`` as given.

    Raises
    ------
    InputError
        One line naming the file, the line, the agents, the constraint and the value.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"a graph file must be a path; got {type(path).__name__} {path!r}")
    name = os.fsdecode(path)
    path = Path(path)
    fmt = _check_format(format)
    data = _read_bytes(path, name)
    if fmt is None:
        fmt = EXTENSIONS.get(path.suffix.lower())
        if fmt == "matrix" or fmt is None:
            fmt = sniff_format(data) or "matrix"
    if fmt in ("graphml", "gml"):
        return _read_networkx(data, name, fmt)
    text = _decode(data, name, path)
    try:
        return _parse_matrix(text, name) if fmt == "matrix" else _parse_lists(text, name, fmt)
    except InputError as exc:
        other = sniff_format(data)
        if other:                                   # e.g. --format matrix on a GraphML file
            raise InputError(f"{exc}; the file looks like {_TITLE[other]}: use --format {other}") from None
        raise


def sniff_format(data: bytes | str) -> str | None:
    """``"graphml"`` or ``"gml"`` when the content starts like one, else ``None``.

    GraphML: the first non-blank characters are ``<?xml`` or ``<graphml`` (any XML is tried as
    GraphML). GML: the first line that is not blank nor a ``#`` comment starts with
    ``graph [`` (or GML's ``Creator`` / ``Version`` keys).
    """
    if isinstance(data, bytes):
        data = data[:4096].decode("utf-8", errors="replace")
    head = data[:4096].lstrip("\ufeff \t\r\n")
    if head.startswith(("<?xml", "<graphml", "<!--")):
        return "graphml"
    for line in head.split("\n"):
        s = line.strip()
        if s and not s.startswith("#"):
            return "gml" if re.match(r"(graph\s*\[|creator\s|version\s)", s, flags=re.IGNORECASE) else None
    return None


def _check_format(format) -> str | None:
    if format is None:
        return None
    if isinstance(format, str) and format.strip().lower() in FORMATS:
        return format.strip().lower()
    hint = ""
    if isinstance(format, str):
        key = "." + format.strip().lower().lstrip(".")
        alias = {".xml": "graphml", ".edge": "edgelist", ".adjacency": "matrix"}.get(key) or EXTENSIONS.get(key)
        hint = f"; did you mean '{alias}'?" if alias and key != "." else suggest(format, FORMATS)
    raise InputError(f"format must be one of {', '.join(FORMATS)}; got {format!r}{hint}")


def _read_bytes(path: Path, name: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise InputError(f"{name}: the graph file cannot be read ({exc.strerror or exc})") from None


def _decode(data: bytes, name: str, path: Path) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        hint = " (a MATLAB .mat file? save the matrix as text: writematrix(A, 'g.txt'))" if path.suffix.lower() == ".mat" else ""
        raise InputError(f"{name} line {line}: a graph file must be UTF-8 text; got the byte "
                         f"0x{data[exc.start]:02x}{hint}") from None


def _lines(text: str):
    """``(line number from 1, line)``: split at ``\\n`` only, as editors count lines."""
    for k, line in enumerate(text.split("\n"), 1):
        yield k, line.rstrip("\r")


# --- matrix -------------------------------------------------------------------------------

_EDGELIST_HINT = "; is it an edge list ('u v' per line: u sends to v)? use --format edgelist"


def _parse_matrix(text: str, name: str) -> Graph:
    rows = []                                               # (line number, tokens)
    for k, line in _lines(text):
        tokens = line.split("#", 1)[0].replace(",", " ").split()
        if tokens:
            rows.append((k, tokens))
    if not rows:
        raise InputError(f"{name}: an adjacency matrix must have at least one row of 0/1; got none")
    width = len(rows[0][1])
    if width > MATRIX_MAX_AGENTS:
        raise InputError(f"{name} line {rows[0][0]}: an adjacency matrix may have at most {MATRIX_MAX_AGENTS} columns "
                         f"(agents; an edge list has no such limit); got {width}")
    hint = _EDGELIST_HINT if all(len(t) in (2, 3) for _, t in rows) else ""
    for k, tokens in rows:
        if len(tokens) != width:
            raise InputError(f"{name} line {k}: every row of an adjacency matrix must have {width} entries, "
                             f"as line {rows[0][0]} has; got {len(tokens)}{hint}")
    if len(rows) != width:
        raise InputError(f"{name}: an adjacency matrix must be square; got {len(rows)} rows of {width} entries{hint}")
    A = np.zeros((width, width), dtype=np.int8)
    for i, (k, tokens) in enumerate(rows):
        for j, tok in enumerate(tokens):
            try:
                value, shown = float(tok), tok
            except ValueError:
                value, shown = None, repr(tok)
            if value not in (0.0, 1.0):
                raise InputError(f"{name} line {k}, column {j + 1}: adjacency entries must be 0 or 1; got {shown}"
                                 f" (a_{i + 1},{j + 1}: agent {j + 1} -> agent {i + 1}){hint}")
            A[i, j] = value
    loops = np.flatnonzero(np.diag(A))
    if loops.size:
        i = int(loops[0])
        raise InputError(f"{name} line {rows[i][0]}, column {i + 1}: an agent cannot send to itself (the diagonal "
                         f"must be 0: no self loops); got 1 for agent {i + 1}")
    return Graph(width, np.argwhere(A), name)


# --- edge lists and adjacency lists -------------------------------------------------------

def _agent(tok: str, name: str, k: int) -> int:
    if not _AGENT.fullmatch(tok) or int(tok) < 1:
        raise InputError(f"{name} line {k}: agent numbers must be integers >= 1; got {tok!r}")
    if len(tok) > 12 or int(tok) > MAX_AGENTS:
        raise InputError(f"{name} line {k}: agent numbers must be <= {MAX_AGENTS} (the most agents a graph may "
                         f"have); got {tok[:30]}{'...' if len(tok) > 30 else ''}")
    return int(tok)


def _weight_is_one(value) -> bool:
    if isinstance(value, str):
        value = value.strip()
    try:
        return float(value) == 1.0
    except (TypeError, ValueError):
        return False


def _parse_lists(text: str, name: str, fmt: str) -> Graph:
    declared = None                                         # (N, line number)
    arcs = []                                               # (line number, sender u, receiver v), from 1
    seen = {}                                               # agent -> first line naming it
    for k, line in _lines(text):
        m = _HEADER.fullmatch(line.strip())
        if m:
            value = m[1].strip()
            if declared is not None:
                raise InputError(f"{name} line {k}: '# agents: N' may be given once; got it on lines {declared[1]} and {k}")
            if not _AGENT.fullmatch(value) or int(value) < 1:
                raise InputError(f"{name} line {k}: '# agents: N' needs an integer N >= 1; got {value!r}")
            if len(value) > 12 or int(value) > MAX_AGENTS:
                raise InputError(f"{name} line {k}: '# agents: N' needs N <= {MAX_AGENTS} (the most agents a graph "
                                 f"may have); got {value[:30]}")
            declared = (int(value), k)
            continue
        head, brace, rest = line.partition("{")
        if "#" in head:
            head, brace, rest = head.split("#", 1)[0], "", ""
        tokens = head.replace(",", " ").split()
        if not tokens and not brace:
            continue
        if fmt == "edgelist":
            u, v = _edgelist_line(tokens, brace + rest, name, k, line)
            arcs.append((k, u, v))
            seen.setdefault(u, k)
            seen.setdefault(v, k)
        else:
            if brace:
                raise InputError(f"{name} line {k}: agent numbers must be integers >= 1; got {('{' + rest).strip()!r}")
            u = _agent(tokens[0], name, k)
            seen.setdefault(u, k)
            for tok in tokens[1:]:
                v = _agent(tok, name, k)
                if v == u:
                    raise InputError(f"{name} line {k}: an agent cannot send to itself (no self loops); "
                                     f"got agent {u} in its own list")
                seen.setdefault(v, k)
                arcs.append((k, u, v))
    if not seen and declared is None:
        what = "arc 'u v'" if fmt == "edgelist" else "line 'u v1 v2 ...'"
        raise InputError(f"{name}: an {_TITLE[fmt]} must hold at least one {what} or an '# agents: N' line; got none")
    n = max(seen, default=0)
    if declared is not None:
        if n > declared[0]:
            a = min((k, a) for a, k in seen.items() if a > declared[0])
            raise InputError(f"{name} line {a[0]}: agent numbers must be <= {declared[0]} (the '# agents: "
                             f"{declared[0]}' of line {declared[1]}); got {a[1]}")
        n = declared[0]
    pairs = np.array([(v - 1, u - 1) for _, u, v in arcs], dtype=np.int64).reshape(-1, 2)
    return Graph(n, pairs, name)


def _edgelist_line(tokens, extra: str, name: str, k: int, line: str):
    extra = extra.strip()
    if len(tokens) < 2 or len(tokens) > 3 or (extra and len(tokens) != 2):
        got = f"{len(tokens)} column{'s' if len(tokens) != 1 else ''} {line.strip()!r}"
        hint = ""
        if len(tokens) == 1 and not extra:
            hint = " (an isolated agent? give the number of agents in a '# agents: N' line)"
        elif len(tokens) > 3 and all(t in ("0", "1") for t in tokens):
            hint = " (a row of an adjacency matrix? use --format matrix)"
        raise InputError(f"{name} line {k}: an edge-list line must be 'u v' (u sends to v) or 'u v weight'; "
                         f"got {got}{hint}")
    u, v = _agent(tokens[0], name, k), _agent(tokens[1], name, k)
    if len(tokens) == 3:
        weight, shown = tokens[2], repr(tokens[2])
    elif extra:
        try:
            attrs = ast.literal_eval(extra)
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
            attrs = None
        if not isinstance(attrs, dict):
            raise InputError(f"{name} line {k}: the third column must be a weight or a networkx attribute dict "
                             f"such as {{'weight': 1}}; got {extra!r}")
        weight, shown = attrs.get("weight", 1), repr(attrs.get("weight"))
    else:
        weight, shown = 1, "1"
    if not _weight_is_one(weight):
        raise InputError(f"{name} line {k}: arc weights must be 1 (weighted graphs are not supported); "
                         f"got {shown} on the arc {u} -> {v}")
    if u == v:
        raise InputError(f"{name} line {k}: an agent cannot send to itself (no self loops); got the arc {u} -> {v}")
    return u, v


# --- GraphML, GML and networkx graphs ----------------------------------------------------

def _read_networkx(data: bytes, name: str, fmt: str) -> Graph:
    import xml.etree.ElementTree as ET

    import networkx as nx

    try:
        with warnings.catch_warnings():                 # e.g. "No key type for id d0. Using string"
            warnings.simplefilter("ignore")
            if fmt == "graphml":
                G = nx.read_graphml(io.BytesIO(data))
            else:
                G = nx.read_gml(io.BytesIO(data), label=None)
    except (nx.NetworkXError, ET.ParseError, ValueError, LookupError, TypeError, AttributeError,
            RecursionError) as exc:
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"{name}: not a valid {_TITLE[fmt]} file ({why[:300]})") from None
    if fmt == "gml":
        labels = [G.nodes[v].get("label") for v in G]
        if all(isinstance(x, str) for x in labels) and len(set(labels)) == len(labels):
            G = nx.relabel_nodes(G, dict(zip(G, labels)))
    return graph_from_networkx(G, label=name)


def _int_like(x) -> int | None:
    """The integer a node label stands for (``3``, ``"3"``, ``"-1"``), else ``None``."""
    if isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_)):
        return int(x)
    if isinstance(x, str) and re.fullmatch(r"[+-]?[0-9]+", x):
        return int(x)
    return None


def _order_key(x):
    """Sorted order of node labels: integers (and strings of them) by value, then the rest as text."""
    i = _int_like(x)
    return (0, i, "") if i is not None else (1, 0, str(x))


def graph_from_networkx(G, *, label: str | None = None) -> Graph:
    """The :class:`Graph` of a networkx graph.

    Parameters
    ----------
    G : networkx.Graph or networkx.DiGraph
        A directed edge ``u -> v`` means u sends to v; an undirected edge gives both arcs. A
        multigraph is accepted only without parallel edges.
    label : str, optional
        For messages and reports; default ``G.name`` or ``"networkx graph"``.

    Notes
    -----
    Nodes that are the integers ``1..N`` (or strings of them, as GraphML and GML give) are the
    agent numbers. Otherwise the nodes are numbered ``1..N`` in sorted order: integer labels
    by value first (a graph numbered from 0 keeps its order), then the others as text; the
    labels are kept in :attr:`Graph.names`. An edge attribute ``weight`` other than 1, a self
    loop or a parallel edge is refused (:class:`InputError`).
    """
    import networkx as nx

    label = label or (getattr(G, "name", "") if isinstance(G, nx.Graph) else "") or "networkx graph"
    if not isinstance(G, nx.Graph):
        raise InputError(f"a graph must be a networkx Graph or DiGraph; got {type(G).__name__}")
    nodes = list(G.nodes)
    if not nodes:
        raise InputError(f"{label}: a graph must have at least one agent; got no nodes")
    if len(nodes) > MAX_AGENTS:
        raise InputError(f"{label}: a graph may have at most {MAX_AGENTS} agents; got {len(nodes)} nodes")
    numbers = [_int_like(x) for x in nodes]
    if set(numbers) == set(range(1, len(nodes) + 1)):
        agent = dict(zip(nodes, numbers))
        names = None
    else:
        try:
            order = sorted(nodes, key=_order_key)
        except TypeError:
            order = sorted(nodes, key=lambda x: (1, 0, str(x)))
        agent = {x: a for a, x in enumerate(order, 1)}
        names = tuple(str(x) for x in order)

    def who(x) -> str:
        return f"agent {agent[x]}" + (f" ({str(x)!r})" if names is not None else "")

    directed = G.is_directed()
    arrow = "->" if directed else "--"
    if G.is_multigraph():
        for u, v in set(G.edges()):
            count = G.number_of_edges(u, v)
            if count > 1:
                raise InputError(f"{label}: parallel edges are not supported (an adjacency entry is 0 or 1); "
                                 f"got {count} edges {who(u)} {arrow} {who(v)}")
    arcs = []
    for u, v, data in G.edges(data=True):
        if u == v:
            raise InputError(f"{label}: an agent cannot send to itself (no self loops); got a self loop on {who(u)}")
        if "weight" in data and not _weight_is_one(data["weight"]):
            raise InputError(f"{label}: edge weights must be 1 (weighted graphs are not supported); "
                             f"got weight {data['weight']!r} on the edge {who(u)} {arrow} {who(v)}")
        a, b = agent[u] - 1, agent[v] - 1
        arcs.append((b, a))
        if not directed:
            arcs.append((a, b))
    return Graph(len(nodes), np.array(arcs, dtype=np.int64).reshape(-1, 2), label, names)
