"""Walls: static polygons and polylines with a thickness, and the distance from points to them.

A wall is a *centreline*, an open polyline or a closed polygon, and a thickness ``2 h``:

* a **polyline** (``shape = "polyline"``) is the set of points within ``h`` of its segments
  (a line of zero thickness when ``h = 0``); a polyline whose last point is its first is a
  closed ring, a room's boundary, with nothing solid inside;
* a **polygon** (``shape = "polygon"``, convex or not, closed implicitly) is solid: its
  inside and every point within ``h`` of its boundary.

For a point ``p`` and a wall, with ``c`` the nearest point of the centreline (a polygon's
boundary) and ``d = |p - c|``:

==========================  ====================  ============================================
where ``p`` is              signed distance ``s``  nearest surface point ``e``
==========================  ====================  ============================================
outside the wall            ``d - h > 0``          ``c + h (p - c) / d``
inside a polyline's band    ``d - h <= 0``         ``c + h (p - c) / d``
inside a polygon            ``-(d + h) < 0``       ``c + h (c - p) / d``
==========================  ====================  ============================================

(``d = 0``: the segment's normal stands for the direction; for a polygon, the outward one.)
``|s|`` is the distance from ``p`` to ``e``: outside, ``e`` is the nearest point of the wall
and ``s`` the clearance; inside, ``e`` is where the wall is left most directly and ``-s``
the depth. What the agents perceive (:func:`wall_perception`) is the point ``q = e`` outside
and ``q = 2 p - e`` (``e`` mirrored through ``p``) inside: always on the wall's side of
``p`` at distance ``|s|``, so a law that pushes away from ``q`` pushes out of the wall.

Array shapes: ``P`` points, ``S`` segments, ``W`` walls; segments are stored wall by wall.
The search has a dense path (every point against every segment) and an indexed one for many
points and segments (:func:`wall_pairs`: a grid of cells listing the segments near them,
:class:`SegmentGrid`); both give the same pairs and numbers (``tests/test_walls.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

__all__ = ["Walls", "SegmentGrid", "make_walls", "no_walls", "closest_on_segments", "wall_distances", "WallDistances",
           "wall_pairs", "WallPairs", "nearest_wall", "first_hit", "segment_pairs", "segment_perception", "wall_perception", "walls_from_geometry", "INDEX_MIN_PAIRS"]

#: Points x segments from which :func:`wall_pairs` (``method="auto"``) takes the index.
INDEX_MIN_PAIRS = 200_000


@dataclass(frozen=True, eq=False)
class Walls:
    """``W`` walls as ``S`` segments, stored wall by wall (see the module docstring)."""

    start: np.ndarray             # (S, 2) segment starts
    end: np.ndarray               # (S, 2) segment ends
    wall: np.ndarray              # (S,) the wall of each segment, nondecreasing
    first: np.ndarray             # (W,) each wall's first segment
    half_thickness: np.ndarray    # (W,) h
    solid: np.ndarray             # (W,) bool: a polygon (its inside is wall)
    collision_radius: np.ndarray  # (W,) agent centre to wall surface distance counted as a contact
    vertices: tuple = field(default=())   # W arrays (P_w, 2): the points as given (a polygon not closed)
    outward: np.ndarray | None = None     # (S, 2) unit normal: out of a polygon, to the left of a polyline

    @property
    def count(self) -> int:
        return len(self.first)

    @property
    def n_segments(self) -> int:
        return len(self.start)

    def __bool__(self) -> bool:
        return self.count > 0

    @cached_property
    def end_vertex(self) -> np.ndarray:
        """``(S,)`` the vertex each segment ends at, named by the segment that starts there
        (the next one of its wall; a polygon's last ends at its first), or ``S + w`` for the
        end of polyline ``w``."""
        S = self.n_segments
        nxt = np.arange(S) + 1
        last = np.r_[self.first[1:], S] - 1                      # each wall's last segment
        nxt[last] = np.where(self.solid, self.first, S + np.arange(self.count))
        return nxt

    @cached_property
    def segment_half(self) -> np.ndarray:
        """``h`` of each segment's wall, ``(S,)``."""
        return self.half_thickness[self.wall]

    @cached_property
    def polygon_rings(self) -> list[np.ndarray]:
        """Each wall's centreline as drawn: a polyline's points, a polygon's closed ring."""
        return [np.vstack([v, v[:1]]) if s else v for v, s in zip(self.vertices, self.solid)]

    @cached_property
    def _index(self):
        return _SegmentIndex(self)

    @cached_property
    def rvo(self) -> "RVOObstacles":
        """The walls as RVO2 obstacles (``RVOSimulator::addObstacle``): a polygon counter-clockwise;
        an open polyline as one two-vertex obstacle per segment (RVO2's segment: both sides,
        both ends convex), so that a face turned away behind another is no concave corner to
        stretch a cut-off line over; a closed ring twice, counter-clockwise (an obstacle seen
        from outside) and clockwise (a boundary seen from inside)."""
        loops = []
        for w, verts in enumerate(self.vertices):
            v = np.asarray(verts, float)
            if self.solid[w]:
                loops.append((w, _ccw(v)))
            elif len(v) >= 4 and np.array_equal(v[0], v[-1]):
                ring = _ccw(v[:-1])
                loops += [(w, ring), (w, ring[::-1].copy())]
            else:
                loops += [(w, v[i:i + 2].copy()) for i in range(len(v) - 1)]
        point, nxt, prv, unit, convex, half, wall = [], [], [], [], [], [], []
        base = 0
        for w, loop in loops:
            n = len(loop)
            i = np.arange(n)
            nx, pv = (i + 1) % n, (i - 1) % n
            d = loop[nx] - loop
            unit.append(d / np.hypot(d[:, 0], d[:, 1])[:, None])
            if n == 2:
                convex.append(np.ones(n, bool))
            else:          # leftOf(prev, this, next) >= 0, RVO2's det(prev - next, this - prev)
                a, b, c = loop[pv], loop, loop[nx]
                convex.append(((a[:, 0] - c[:, 0]) * (b[:, 1] - a[:, 1]) - (a[:, 1] - c[:, 1]) * (b[:, 0] - a[:, 0])) >= 0)
            point.append(loop)
            nxt.append(base + nx)
            prv.append(base + pv)
            half.append(np.full(n, self.half_thickness[w]))
            wall.append(np.full(n, w, np.intp))
            base += n
        if not loops:
            z = np.zeros(0, np.intp)
            return RVOObstacles(np.zeros((0, 2)), z, z, np.zeros((0, 2)), np.zeros(0, bool), np.zeros(0), z)
        return RVOObstacles(np.concatenate(point), np.concatenate(nxt), np.concatenate(prv), np.concatenate(unit),
                            np.concatenate(convex), np.concatenate(half), np.concatenate(wall))


@dataclass(frozen=True)
class RVOObstacles:
    """RVO2's obstacle vertices (``Obstacle``): ``point`` ``(V, 2)``, the ``next`` and ``prev``
    vertex of its polygon, ``unit`` (``unitDir_``, toward the next), ``convex`` (``isConvex_``),
    the ``half``-thickness and the ``wall`` each came from. Vertex ``i`` with its next is an edge."""

    point: np.ndarray
    next: np.ndarray
    prev: np.ndarray
    unit: np.ndarray
    convex: np.ndarray
    half: np.ndarray
    wall: np.ndarray


def _ccw(v: np.ndarray) -> np.ndarray:
    """The ring ``v`` (not closed) counter-clockwise."""
    nxt = np.roll(v, -1, axis=0)
    area2 = float(np.sum(v[:, 0] * nxt[:, 1] - nxt[:, 0] * v[:, 1]))
    return v.copy() if area2 >= 0 else v[::-1].copy()


def no_walls() -> Walls:
    z2, zi = np.zeros((0, 2)), np.zeros(0, np.intp)
    return Walls(start=z2, end=z2, wall=zi, first=zi, half_thickness=np.zeros(0), solid=np.zeros(0, bool),
                 collision_radius=np.zeros(0), vertices=(), outward=z2)


def make_walls(specs) -> Walls:
    """:class:`Walls` from validated specs: ``[[walls]]`` tables (``WallConfig``) or dicts with
    ``shape`` (``"polyline"`` or ``"polygon"``), ``points`` ``(P, 2)``, ``thickness`` and
    ``collision_radius``."""
    starts, ends, owner, first, outward, verts = [], [], [], [], [], []
    half, solid, radius = [], [], []
    for w, spec in enumerate(specs):
        get = spec.get if isinstance(spec, dict) else lambda k, d=None, s=spec: getattr(s, k, d)
        pts = np.asarray(get("points"), float).reshape(-1, 2)
        is_polygon = get("shape", "polyline") == "polygon"
        if is_polygon and len(pts) > 3 and np.array_equal(pts[0], pts[-1]):
            pts = pts[:-1]                           # a closing point repeated: the ring is implicit
        a = pts if is_polygon else pts[:-1]
        b = np.roll(pts, -1, axis=0) if is_polygon else pts[1:]
        first.append(sum(len(s) for s in starts))
        starts.append(a)
        ends.append(b)
        owner.append(np.full(len(a), w, np.intp))
        t = b - a
        length = np.hypot(t[:, 0], t[:, 1])
        left = np.stack([-t[:, 1], t[:, 0]], axis=1) / length[:, None]
        if is_polygon:
            area2 = np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1])    # > 0: counter-clockwise
            left = -left if area2 > 0 else left          # outward: the right of a ccw edge
        outward.append(left)
        verts.append(pts.copy())
        half.append(0.5 * float(get("thickness", 0.0)))
        solid.append(is_polygon)
        radius.append(float(get("collision_radius", 0.1)))
    if not starts:
        return no_walls()
    return Walls(start=np.concatenate(starts), end=np.concatenate(ends), wall=np.concatenate(owner),
                 first=np.asarray(first, np.intp), half_thickness=np.asarray(half, float),
                 solid=np.asarray(solid, bool), collision_radius=np.asarray(radius, float),
                 vertices=tuple(verts), outward=np.concatenate(outward))


def closest_on_segments(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The closest point of segment ``a``-``b`` to ``p`` (arrays broadcast, ``(..., 2)``):
    ``a + t (b - a)`` with ``t = clip((p - a) . (b - a) / |b - a|^2, 0, 1)``.

    >>> closest_on_segments(np.array([1.0, 2.0]), np.array([0.0, 0.0]), np.array([4.0, 0.0]))
    array([1., 0.])
    >>> closest_on_segments(np.array([-3.0, 1.0]), np.array([0.0, 0.0]), np.array([4.0, 0.0]))
    array([0., 0.])
    """
    ab = b - a
    ap = p - a
    length2 = ab[..., 0] * ab[..., 0] + ab[..., 1] * ab[..., 1]
    t = np.clip((ap[..., 0] * ab[..., 0] + ap[..., 1] * ab[..., 1]) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    c = a + t[..., None] * ab
    return np.where((t >= 1.0)[..., None], b, c)        # an end exactly (two segments meeting there agree)


def _crosses(px, py, ax, ay, bx, by):
    """Whether the ray from ``(px, py)`` toward +x crosses segment a-b (the even-odd rule:
    half-open in y, so a vertex on the ray counts once)."""
    straddle = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = ax + (py - ay) * (bx - ax) / (by - ay)
    return straddle & (px < x_at)


@dataclass(frozen=True)
class WallDistances:
    """Every point against every wall: ``signed`` ``(P, W)`` (negative inside), ``surface``
    ``(P, W, 2)`` the nearest surface point ``e`` (see the module docstring), ``segment``
    ``(P, W)`` the nearest segment."""

    signed: np.ndarray
    surface: np.ndarray
    segment: np.ndarray


def _finish(p, c, d, seg, walls: Walls, inside):
    """Signed distance and surface point from the nearest centreline point ``c`` (``(..., 2)``),
    its distance ``d``, the segment ``seg`` and the inside-polygon mask (shapes broadcast)."""
    h = walls.segment_half[seg]
    normal = walls.outward[seg]
    away = p - c                                     # from the centreline to the point
    safe = np.where(d > 0, d, 1.0)[..., None]
    u = np.where((d > 0)[..., None], away / safe, np.where(inside[..., None], -normal, normal))
    # outward direction of the surface seen from p: outside/band along u, inside a polygon against it
    direction = np.where(inside[..., None], -u, u)
    surface = c + h[..., None] * direction
    signed = np.where(inside, -(d + h), d - h)
    return signed, surface


def wall_distances(points: np.ndarray, walls: Walls) -> WallDistances:
    """Every point ``(P, 2)`` against every wall (the dense path: ``P x S`` distances)."""
    P, W, S = len(points), walls.count, walls.n_segments
    if W == 0 or P == 0:
        return WallDistances(np.zeros((P, W)), np.zeros((P, W, 2)), np.zeros((P, W), np.intp))
    p = points[:, None, :]
    c = closest_on_segments(p, walls.start[None], walls.end[None])            # (P, S, 2)
    diff = p - c
    d2 = diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1]
    best = np.minimum.reduceat(d2, walls.first, axis=1)                       # (P, W)
    index = np.where(d2 == best[:, walls.wall], np.arange(S)[None], S)
    seg = np.minimum.reduceat(index, walls.first, axis=1)                     # first nearest segment
    rows = np.arange(P)[:, None]
    c_best = c[rows, seg]
    d = np.sqrt(best)
    inside = _inside_dense(points, walls)
    signed, surface = _finish(points[:, None, :], c_best, d, seg, walls, inside)
    return WallDistances(signed=signed, surface=surface, segment=seg)


def _inside_dense(points: np.ndarray, walls: Walls) -> np.ndarray:
    """``(P, W)``: the point is inside the wall's polygon (even-odd rule; False for polylines)."""
    P, W = len(points), walls.count
    if not walls.solid.any():
        return np.zeros((P, W), bool)
    cross = _crosses(points[:, 0:1], points[:, 1:2], walls.start[None, :, 0], walls.start[None, :, 1],
                     walls.end[None, :, 0], walls.end[None, :, 1])
    odd = np.add.reduceat(cross.astype(np.int64), walls.first, axis=1) % 2 == 1
    return odd & walls.solid[None]


@dataclass(frozen=True)
class WallPairs:
    """The (point, wall) pairs within a radius, sorted by (point, wall): ``point``, ``wall``
    ``(Q,)``, ``signed`` ``(Q,)``, ``surface`` ``(Q, 2)``, ``segment`` ``(Q,)``."""

    point: np.ndarray
    wall: np.ndarray
    signed: np.ndarray
    surface: np.ndarray
    segment: np.ndarray

    def __len__(self) -> int:
        return len(self.point)

    def perceived(self, points: np.ndarray) -> np.ndarray:
        """``q`` of each pair (``points`` the query points ``(P, 2)``): ``e`` outside, mirrored inside."""
        p = points[self.point]
        return np.where((self.signed < 0)[:, None], 2.0 * p - self.surface, self.surface)


def wall_pairs(points: np.ndarray, walls: Walls, radius: float, *, method: str = "auto") -> WallPairs:
    """The (point, wall) pairs with signed distance ``<= radius`` (inside a wall: always).

    ``method``: ``"dense"`` (:func:`wall_distances`), ``"index"`` (a KD-tree over pieces of
    the segments, then the exact distances of the candidates; polygons' insides by the
    even-odd rule on the points within each polygon's bounding box) or ``"auto"`` (the index
    from :data:`INDEX_MIN_PAIRS` point-segment pairs). Both give the same pairs and values."""
    P = len(points)
    if method == "auto":
        method = "index" if P * walls.n_segments >= INDEX_MIN_PAIRS else "dense"
    if walls.count == 0 or P == 0:
        z = np.zeros(0, np.intp)
        return WallPairs(z, z, np.zeros(0), np.zeros((0, 2)), z)
    if method == "dense":
        dist = wall_distances(points, walls)
        i, w = np.nonzero(dist.signed <= radius)
        return WallPairs(i, w, dist.signed[i, w], dist.surface[i, w], dist.segment[i, w])
    if method != "index":
        raise ValueError(f"method must be 'auto', 'dense' or 'index'; got {method!r}")
    return walls._index.pairs(points, radius)


class SegmentGrid:
    """Candidate segments by a uniform grid: each segment is listed in every cell its bounding
    box, grown by ``cell + h``, meets; a point within ``r <= cell`` of a segment's capsule
    (radius ``h``) is then in one of those cells. Occupied cells are kept sorted (a hash of
    the plane, not a dense raster): memory grows with the segments, not with the area.

    ``start``, ``end`` ``(S, 2)``, ``half`` ``(S,)``; ``cell`` > 0, m."""

    def __init__(self, start: np.ndarray, end: np.ndarray, half: np.ndarray, cell: float):
        self.cell = float(cell)
        lo = np.minimum(start, end) - (self.cell + half)[:, None]
        hi = np.maximum(start, end) + (self.cell + half)[:, None]
        self.origin = lo.min(axis=0)
        c0 = np.floor((lo - self.origin) / self.cell).astype(np.int64)
        c1 = np.floor((hi - self.origin) / self.cell).astype(np.int64)
        self.rows = int(c1[:, 1].max()) + 2                 # cells per column, for the linear cell id
        nx, ny = c1[:, 0] - c0[:, 0] + 1, c1[:, 1] - c0[:, 1] + 1
        n = nx * ny
        seg = np.repeat(np.arange(len(start)), n)
        k = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        cid = (c0[seg, 0] + k % nx[seg]) * self.rows + (c0[seg, 1] + k // nx[seg])
        order = np.argsort(cid * len(start) + seg, kind="stable")
        cid, self.cell_segment = cid[order], seg[order]
        self.cells, first = np.unique(cid, return_index=True)
        self.offsets = np.append(first, len(cid))

    def candidates(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(point, segment)`` pairs, sorted by point then segment: every segment listed in
        each point's cell."""
        c = np.floor((points - self.origin) / self.cell).astype(np.int64)
        ok = (c >= 0).all(axis=1) & (c[:, 1] < self.rows - 1)
        cid = c[:, 0] * self.rows + c[:, 1]
        at = np.minimum(np.searchsorted(self.cells, cid), len(self.cells) - 1)
        found = ok & (self.cells[at] == cid)
        count = np.where(found, self.offsets[at + 1] - self.offsets[at], 0)
        point = np.repeat(np.arange(len(points)), count)
        k = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
        return point, self.cell_segment[np.repeat(self.offsets[at], count) + k]


class _SegmentIndex:
    """The walls' index: :class:`SegmentGrid` for the pairs within a radius (one grid per
    radius class, cells no smaller than the median segment), a KD-tree over the segments'
    pieces for the nearest wall of each point; polygons large enough to hold a point far
    from their boundary are tested for it on their bounding box."""

    _GROWTH = 1.25                     # grid cells come in sizes base * 1.25^k

    def __init__(self, walls: Walls):
        self.walls = walls
        a, b = walls.start, walls.end
        length = np.hypot(*(b - a).T)
        self.base = max(float(np.median(length)), 1e-6)
        self.grids: dict[int, SegmentGrid] = {}
        self._memo = None
        self._pairs_memo = None
        # the polygons' boxes and the depth a point inside can be from their boundary
        self.polygons = np.flatnonzero(walls.solid)
        self.box_lo = np.array([walls.vertices[w].min(axis=0) for w in self.polygons]).reshape(-1, 2)
        self.box_hi = np.array([walls.vertices[w].max(axis=0) for w in self.polygons]).reshape(-1, 2)
        # the boxes a little larger: a point on a polygon's boundary may count as inside by rounding
        # in the crossing test; one farther out than this never does
        pad = 1e-9 * (1.0 + np.maximum(np.abs(self.box_lo), np.abs(self.box_hi)).max(axis=1, keepdims=True))
        self.box_lo, self.box_hi = self.box_lo - pad, self.box_hi + pad
        self.depth = 0.5 * (self.box_hi - self.box_lo).min(axis=1) if len(self.polygons) else np.zeros(0)
        self.size = np.array([len(walls.vertices[w]) for w in range(walls.count)])

    def grid(self, radius: float) -> SegmentGrid:
        k = self._class(radius)
        if k not in self.grids:
            w = self.walls
            self.grids[k] = SegmentGrid(w.start, w.end, w.segment_half, self.base * self._GROWTH ** k)
        return self.grids[k]

    def candidates(self, points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """``(point, segment)``: every segment that may be within ``radius`` of each point's
        surface distance (a superset; sorted by point, then segment).

        The last answer is kept: the same points asked again within the same or a smaller
        radius class (one step's sensing, law and metrics) get it back, checked equal."""
        k = self._class(float(radius))
        memo = self._memo
        if memo is not None and memo[0] >= k and memo[1].shape == points.shape and np.array_equal(memo[1], points):
            return memo[2], memo[3]
        point, seg = self.grid(float(radius)).candidates(points)
        self._memo = (k, np.array(points, copy=True), point, seg, {})
        return point, seg

    def closest(self, points: np.ndarray, point: np.ndarray, seg: np.ndarray):
        """``(c (Q, 2), d2 (Q,))`` of the candidates: the nearest centreline points and squared
        distances (kept with the last candidates)."""
        memo = self._memo
        cached = memo is not None and memo[2] is point and memo[3] is seg
        if cached and "closest" in memo[4]:
            return memo[4]["closest"]
        c = closest_on_segments(points[point], self.walls.start[seg], self.walls.end[seg])
        diff = points[point] - c
        out = (c, diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1])
        if cached:
            memo[4]["closest"] = out
        return out

    def _class(self, radius: float) -> int:
        return max(0, int(np.ceil(np.log(max(radius, 1e-12) / self.base) / np.log(self._GROWTH) - 1e-9)))

    @cached_property
    def _tree(self):
        from scipy.spatial import cKDTree

        w = self.walls
        a, b = w.start, w.end
        length = np.hypot(*(b - a).T)
        count = np.maximum(np.ceil(length / self.base).astype(np.intp), 1)
        seg = np.repeat(np.arange(len(a)), count)
        k = np.arange(len(seg)) - np.repeat(np.cumsum(count) - count, count)
        self.piece_half = float(np.max(0.5 * length[seg] / count[seg]))
        self.piece_segment = seg
        return cKDTree(a[seg] + ((k + 0.5) / count[seg])[:, None] * (b - a)[seg])

    def nearest_bound(self, points: np.ndarray) -> np.ndarray:
        """``(P,)`` upper bounds on each point's signed distance to the walls: the nearest
        piece's middle is on a segment within half a piece of it."""
        dm, _ = self._tree.query(points, k=1)
        return dm + self.piece_half

    def _inside(self, points, point, seg, radius):
        """``(point, wall)`` of the points inside a polygon: among the candidates for the
        polygons no deeper than ``radius + h`` (where a point inside is within reach of the
        boundary), on the bounding box for the others."""
        w = self.walls
        found_p, found_w = [], []
        if not len(self.polygons):
            return np.zeros(0, np.intp), np.zeros(0, np.intp)
        deep = self.depth > radius + w.half_thickness[self.polygons]
        wall = w.wall[seg]
        shallow_poly = np.zeros(w.count, bool)
        shallow_poly[self.polygons[~deep]] = True
        pick = shallow_poly[wall]
        key = point[pick].astype(np.int64) * w.count + wall[pick]          # sorted: candidates by (point, segment)
        key = key[np.r_[True, key[1:] != key[:-1]]] if len(key) else key
        cand_p, cand_w = [key // w.count], [key % w.count]
        for j in np.flatnonzero(deep):                      # the few large polygons: their boxes
            inbox = np.flatnonzero(np.all((points >= self.box_lo[j]) & (points <= self.box_hi[j]), axis=1))
            cand_p.append(inbox)
            cand_w.append(np.full(len(inbox), self.polygons[j]))
        cp = np.concatenate(cand_p).astype(np.intp)
        cw = np.concatenate(cand_w).astype(np.intp)
        if not len(cp):
            return cp, cw
        n = self.size[cw]
        q = np.repeat(np.arange(len(cp)), n)
        k = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        segs = w.first[cw][q] + k
        cross = _crosses(points[cp[q], 0], points[cp[q], 1], w.start[segs, 0], w.start[segs, 1],
                         w.end[segs, 0], w.end[segs, 1])
        odd = np.bincount(q, weights=cross, minlength=len(cp)).astype(np.int64) % 2 == 1
        return cp[odd], cw[odd]

    def pairs(self, points: np.ndarray, radius) -> WallPairs:
        P = len(points)
        if np.ndim(radius) == 0:
            # the same points again within a radius no larger (one step's sensing, then its
            # metrics): the last pairs, filtered (the pairs within a radius are those within a
            # larger one that are within it)
            memo = self._pairs_memo
            if (memo is not None and radius <= memo[0] and memo[1].shape == points.shape
                    and np.array_equal(memo[1], points)):
                got = memo[2]
                if radius == memo[0]:
                    return got
                keep = got.signed <= radius
                return WallPairs(got.point[keep], got.wall[keep], got.signed[keep], got.surface[keep],
                                 got.segment[keep])
        r = np.broadcast_to(np.asarray(radius, float), (P,))
        point, seg = self.candidates(points, float(r.max()) if P else 0.0)
        out = self.exact(points, point, seg, r)
        if np.ndim(radius) == 0:
            self._pairs_memo = (float(radius), np.array(points, copy=True), out)
        return out

    def exact(self, points, point, seg, radius, *, every_polygon: bool = False) -> WallPairs:
        """The pairs within ``radius`` (``(P,)``) among the candidates ``(point, segment)``
        (sorted by point, then segment; every segment within reach among them).
        ``every_polygon``: look for points inside each polygon on its bounding box (the
        candidates were not found within one radius)."""
        walls = self.walls
        P, S = len(points), walls.n_segments
        radius = np.broadcast_to(np.asarray(radius, float), (P,))
        in_p, in_w = self._inside(points, point, seg, -np.inf if every_polygon else float(radius.max()) if P else 0.0)
        if len(in_p):                       # every segment of a polygon holding a point
            n = self.size[in_w]
            q = np.repeat(np.arange(len(in_p)), n)
            k = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
            key = np.unique(np.concatenate([point.astype(np.int64) * S + seg,
                                            in_p[q].astype(np.int64) * S + walls.first[in_w][q] + k]))
            point, seg = (key // S).astype(np.intp), (key % S).astype(np.intp)
        if not len(seg):
            z = np.zeros(0, np.intp)
            return WallPairs(z, z, np.zeros(0), np.zeros((0, 2)), z)
        wall = walls.wall[seg]
        c, d2 = self.closest(points, point, seg)
        # per (point, wall): the smallest d2, the first segment at it (the pairs are sorted by
        # point, then segment, so by (point, wall) too: the groups are runs)
        group = point.astype(np.int64) * walls.count + wall
        starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
        run = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, len(group)]))
        at_min = np.flatnonzero(d2 == np.minimum.reduceat(d2, starts)[run])
        pick = at_min[np.r_[True, run[at_min][1:] != run[at_min][:-1]]]
        point, wall, seg, c, d = point[pick], wall[pick], seg[pick], c[pick], np.sqrt(d2[pick])
        inside = np.isin(point.astype(np.int64) * walls.count + wall, in_p.astype(np.int64) * walls.count + in_w)
        signed, surface = _finish(points[point], c, d, seg, walls, inside)
        keep = signed <= radius[point]
        return WallPairs(point[keep], wall[keep], signed[keep], surface[keep], seg[keep])


def nearest_wall(points: np.ndarray, walls: Walls, *, method: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """``(signed (P,), wall (P,))``: each point's signed distance to its nearest wall (the
    smallest over the walls; ``inf`` and ``-1`` without walls), exactly, by the dense path or
    the index (candidates within an upper bound from the nearest piece)."""
    P = len(points)
    if walls.count == 0 or P == 0:
        return np.full(P, np.inf), np.full(P, -1, np.intp)
    if method == "auto":
        method = "index" if P * walls.n_segments >= INDEX_MIN_PAIRS else "dense"
    if method == "dense":
        signed = wall_distances(points, walls).signed
        w = np.argmin(signed, axis=1)                # the first (lowest) wall at the minimum
        return signed[np.arange(P), w], w
    index = walls._index
    bound = index.nearest_bound(points)
    # the segments with a piece within the bound (plus a piece and the thickness) of each point
    found = index._tree.query_ball_point(points, bound + index.piece_half + float(walls.half_thickness.max()) + 1e-9)
    count = np.fromiter((len(f) for f in found), np.intp, P)
    point = np.repeat(np.arange(P), count)
    seg = index.piece_segment[np.fromiter((j for f in found for j in f), np.intp, int(count.sum()))]
    key = np.unique(point.astype(np.int64) * walls.n_segments + seg)
    pairs = index.exact(points, (key // walls.n_segments).astype(np.intp), (key % walls.n_segments).astype(np.intp),
                        bound, every_polygon=True)
    best = np.full(P, np.inf)
    np.minimum.at(best, pairs.point, pairs.signed)
    at = np.flatnonzero(pairs.signed == best[pairs.point])
    wall = np.full(P, -1, np.intp)
    points_at, first = np.unique(pairs.point[at], return_index=True)     # the lowest wall at the minimum
    wall[points_at] = pairs.wall[at[first]]
    return best, wall


def first_hit(x: np.ndarray, d: np.ndarray, walls: Walls, *, eps: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """Where the moves ``x -> x + d`` (``(R, 2)`` each) first meet a wall's surface: ``(s (R,),
    normal (R, 2))``, the fraction ``s`` in ``(eps, 1]`` of the move (``inf``: none) and the
    surface's unit normal there, pointing back toward ``x``.

    A segment of half-thickness ``h`` is a capsule: its two sides, the lines at ``+-h``, and
    (``h > 0``) the circles of radius ``h`` about its ends; the move enters the first of them it
    reaches while approaching. A polygon's inside is reached through its boundary, so the
    points must start outside every wall.

    >>> w = make_walls([{"points": [[0.0, -1.0], [0.0, 1.0]], "thickness": 0.2}])
    >>> s, n = first_hit(np.array([[-1.0, 0.0]]), np.array([[2.0, 0.0]]), w)
    >>> s.tolist(), n.tolist()         # reaches x = -0.1 after 0.9 m of 2
    ([0.45], [[-1.0, 0.0]])
    """
    R = len(x)
    if walls.count == 0 or R == 0:
        return np.full(R, np.inf), np.zeros((R, 2))
    a, b, h = walls.start[None], walls.end[None], walls.segment_half[None]
    X, D = x[:, None, :], d[:, None, :]
    t = b - a
    length = np.hypot(t[..., 0], t[..., 1])
    u = t / length[..., None]
    n = np.stack([-u[..., 1], u[..., 0]], axis=-1)
    rel = X - a
    offset = rel[..., 0] * n[..., 0] + rel[..., 1] * n[..., 1]           # (R, S)
    rate = D[..., 0] * n[..., 0] + D[..., 1] * n[..., 1]
    side = np.where(offset >= 0, 1.0, -1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_side = (side * h - offset) / rate
        hit_at = X + s_side[..., None] * D
        along = (hit_at[..., 0] - a[..., 0]) * u[..., 0] + (hit_at[..., 1] - a[..., 1]) * u[..., 1]
    ok = (rate * side < 0) & (s_side > eps) & (s_side <= 1.0) & (along >= 0) & (along <= length)
    best = np.where(ok, s_side, np.inf)
    normal = np.broadcast_to(side[..., None] * n, best.shape + (2,))
    if np.any(walls.half_thickness > 0):
        A = D[..., 0] ** 2 + D[..., 1] ** 2                               # (R, 1)
        for c in (a, b):
            rc = X - c
            Bq = rc[..., 0] * D[..., 0] + rc[..., 1] * D[..., 1]
            C = rc[..., 0] ** 2 + rc[..., 1] ** 2 - h * h
            disc = Bq * Bq - A * C
            with np.errstate(divide="ignore", invalid="ignore"):
                s_cap = (-Bq - np.sqrt(np.maximum(disc, 0.0))) / A
            cap_ok = (h > 0) & (C > 0) & (disc >= 0) & (s_cap > eps) & (s_cap <= 1.0) & (s_cap < best)
            if cap_ok.any():
                at = X + s_cap[..., None] * D
                cap_n = (at - c) / np.where(h > 0, h, 1.0)[..., None]
                best = np.where(cap_ok, s_cap, best)
                normal = np.where(cap_ok[..., None], cap_n, normal)
    j = np.argmin(best, axis=1)
    rows = np.arange(R)
    s = best[rows, j]
    nrm = normal[rows, j]
    nrm = nrm / np.maximum(np.hypot(nrm[:, 0], nrm[:, 1]), 1e-300)[:, None]
    return s, nrm


def segment_pairs(points: np.ndarray, walls: Walls, radius: float, *, method: str = "auto"):
    """What :func:`segment_perception` sees, as pairs: ``(point (Q,), key (Q,), position (Q, 2))``
    sorted by (point, key). ``key`` names the place on the walls a point comes from: a vertex
    (``< S``, a segment's start; ``S + w``, the end of polyline ``w``), a segment's inside
    (``S + W + s``) or a wall's way out (``2 S + W + w``), so that two segments meeting at their
    shared end give that end once."""
    P, S, W = len(points), walls.n_segments, walls.count
    z = np.zeros(0, np.intp)
    if S == 0 or P == 0:
        return z, z.astype(np.int64), np.zeros((0, 2))
    if method == "auto":
        method = "index" if P * S >= INDEX_MIN_PAIRS else "dense"
    if method == "dense":
        point = np.repeat(np.arange(P), S)
        seg = np.tile(np.arange(S), P)
        c = closest_on_segments(points[point], walls.start[seg], walls.end[seg])
        diff = points[point] - c
        d = np.sqrt(diff[:, 0] ** 2 + diff[:, 1] ** 2)
    else:
        point, seg = walls._index.candidates(points, radius)
        c, d2 = walls._index.closest(points, point, seg)
        d = np.sqrt(d2)
    p = points[point]
    a = walls.start[seg]
    t_end = np.all(c == walls.end[seg], axis=1)                 # nearest at the segment's end (exactly)
    t_start = ~t_end & np.all(c == a, axis=1)
    signed, surface = _finish(p, c, d, seg, walls, np.zeros(len(point), bool))
    keep = signed <= radius
    # inside a wall (its band, or a polygon): that wall's way out instead of its segments
    if method == "dense":
        anyone_inside = bool((signed < 0).any()) or bool(_inside_dense(points, walls).any())
    else:
        anyone_inside = bool((signed < 0).any()) or len(walls._index._inside(points, point, seg, radius)[0]) > 0
    point, seg, surface, t_start, t_end = point[keep], seg[keep], surface[keep], t_start[keep], t_end[keep]
    key = np.where(t_start, seg, np.where(t_end, walls.end_vertex[seg], S + W + seg)).astype(np.int64)
    out = wall_pairs(points, walls, radius, method=method) if anyone_inside else None
    deep = out.signed < 0 if out is not None else np.zeros(0, bool)
    if deep.any():
        deep_key = out.point[deep].astype(np.int64) * W + out.wall[deep]
        drop = np.isin(point.astype(np.int64) * W + walls.wall[seg], deep_key)
        point = np.concatenate([point[~drop], out.point[deep]])
        key = np.concatenate([key[~drop], 2 * S + W + out.wall[deep].astype(np.int64)])
        surface = np.concatenate([surface[~drop], out.perceived(points)[deep]])
    flat = point.astype(np.int64) * (2 * S + 2 * W) + key
    flat, first = np.unique(flat, return_index=True)              # sorted; one per (point, place)
    return point[first], key[first], surface[first]


def segment_perception(agent_pos: np.ndarray, walls: Walls, radius: float, *, method: str = "auto"):
    """The walls seen segment by segment: ``(position (B, N, K, 2), known (B, N, K))``, for each
    agent the nearest surface point of every segment within ``radius`` (signed distance of the
    segment's capsule), at rest, ``K`` the most any agent has (:func:`segment_pairs`). Two
    segments meeting at their shared end, nearest to both, give it once; a concave corner
    gives one point per side. An agent inside a wall sees that wall's :func:`wall_perception`
    point only (its way out).

    For a segment (a convex set) the gradient of the squared distance is ``2 (p - q)``, ``q``
    the nearest point: a law that treats ``q`` as an obstacle at rest is exact against the
    segment (a barrier ``|p - q|^2 - D^2``, a potential of ``|p - q|``)."""
    B, N, _ = agent_pos.shape
    P = B * N
    point, _, q = segment_pairs(agent_pos.reshape(P, 2), walls, radius, method=method)
    counts = np.bincount(point, minlength=P)
    K = int(counts.max()) if len(point) else 0
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(len(point)) - starts[point]
    position = np.zeros((P, K, 2))
    known = np.zeros((P, K), bool)
    position[point, slot], known[point, slot] = q, True
    return position.reshape(B, N, K, 2), known.reshape(B, N, K)


def wall_perception(agent_pos: np.ndarray, walls: Walls, detection_radius: float, *, method: str = "auto"):
    """What the agents ``(B, N, 2)`` perceive of the walls: ``(position (B, N, W, 2), known
    (B, N, W))``, the perceived point ``q`` of each wall within ``detection_radius`` (signed
    distance ``<= R``; inside a wall always), zero elsewhere. Walls are static and mapped:
    perceived at every step, exactly (no sampling, no noise), with zero velocity."""
    B, N, _ = agent_pos.shape
    W = walls.count
    flat = agent_pos.reshape(B * N, 2)
    pairs = wall_pairs(flat, walls, detection_radius, method=method)
    position = np.zeros((B * N, W, 2))
    known = np.zeros((B * N, W), bool)
    position[pairs.point, pairs.wall] = pairs.perceived(flat)
    known[pairs.point, pairs.wall] = True
    return position.reshape(B, N, W, 2), known.reshape(B, N, W)


# --- shapely geometries --------------------------------------------------------------------


def walls_from_geometry(geometry, *, thickness: float = 0.0, collision_radius: float = 0.1) -> list[dict]:
    """``[[walls]]`` tables (dicts) from a shapely geometry: a ``LineString`` is a polyline, a
    ``LinearRing`` a closed polyline, a ``Polygon`` (without holes) a solid polygon; ``Multi*``
    and ``GeometryCollection`` give one wall per part. Anything else raises ``TypeError``."""
    kind = getattr(geometry, "geom_type", None)
    base = {"thickness": float(thickness), "collision_radius": float(collision_radius)}
    if kind == "LineString":
        return [{"shape": "polyline", "points": [list(map(float, c)) for c in geometry.coords], **base}]
    if kind == "LinearRing":
        return [{"shape": "polyline", "points": [list(map(float, c)) for c in geometry.coords], **base}]
    if kind == "Polygon":
        if len(geometry.interiors):
            raise ValueError("must be a Polygon without holes (give its rings as LinearRings); got one with "
                             f"{len(geometry.interiors)} hole{'s' if len(geometry.interiors) > 1 else ''}")
        return [{"shape": "polygon", "points": [list(map(float, c)) for c in geometry.exterior.coords][:-1], **base}]
    if kind in ("MultiLineString", "MultiPolygon", "GeometryCollection"):
        return [w for part in geometry.geoms for w in walls_from_geometry(part, thickness=thickness,
                                                                          collision_radius=collision_radius)]
    raise TypeError("must be a shapely LineString, LinearRing or Polygon, or a collection of them; got "
                    f"{kind or type(geometry).__name__}")
