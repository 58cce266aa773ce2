"""Walls (docs/walls.md): the geometry, the configuration, what the agents perceive, the
metrics and the outputs.

The geometry is checked three ways: hand-computed values (a point against a segment, a
square, a thick line, inside and out), property tests against shapely (GEOS, an independent
implementation: the nearest wall point is on the wall and no other wall point is nearer),
and the indexed search against the dense one (the same pairs and numbers)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import reformation as rf
from reformation.config.scenario import WallConfig, dumps, parse_scenario, scenario_to_dict, with_overrides
from reformation.config.validation import InputError
from reformation.core.sensing import Perception
from reformation.core.walls import (closest_on_segments, make_walls, nearest_wall, wall_distances, wall_pairs,
                                    wall_perception, walls_from_geometry)
from reformation.metrics import DEFAULT_METRICS, MetricContext, MetricFrame, Metrics
from reformation.sim.compiled import why_not_compiled
from reformation.sim.model import build_model, initial_state
from reformation.sim.step import sensing_stage

from tests.errors import one_line_error

SQUARE = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]


def walls(*specs):
    return make_walls([dict(s) for s in specs])


# --- hand-computed geometry -----------------------------------------------------------------


def test_nearest_point_on_a_segment_by_hand():
    a, b = np.array([1.0, 1.0]), np.array([5.0, 4.0])          # length 5, direction (0.8, 0.6)
    # (4, 1): (p - a) . (b - a) / 25 = (3 * 4 + 0 * 3) / 25 = 0.48 -> a + 0.48 (4, 3) = (2.92, 2.44)
    np.testing.assert_allclose(closest_on_segments(np.array([4.0, 1.0]), a, b), [2.92, 2.44], rtol=0, atol=1e-15)
    # beyond either end: the end itself
    np.testing.assert_array_equal(closest_on_segments(np.array([0.0, -1.0]), a, b), a)
    np.testing.assert_array_equal(closest_on_segments(np.array([9.0, 9.0]), a, b), b)


def test_a_square_block_by_hand():
    w = walls({"shape": "polygon", "points": SQUARE})
    pts = np.array([[3.0, 0.5],      # right of it: 2 m, nearest (1, 0.5)
                    [0.5, 0.25],     # inside: depth 0.25, out through (0.5, 0)
                    [-3.0, -4.0],    # beyond the corner (0, 0): 5 m
                    [1.0, 0.5]])     # on the boundary: 0
    d = wall_distances(pts, w)
    np.testing.assert_allclose(d.signed[:, 0], [2.0, -0.25, 5.0, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(d.surface[:, 0], [[1.0, 0.5], [0.5, 0.0], [0.0, 0.0], [1.0, 0.5]], atol=1e-15)


def test_a_thick_line_by_hand():
    # a line from (0, 0) to (4, 0), 0.2 m thick (h = 0.1)
    w = walls({"shape": "polyline", "points": [[0.0, 0.0], [4.0, 0.0]], "thickness": 0.2})
    pts = np.array([[1.0, 1.0], [1.0, -0.5], [1.0, 0.05], [7.0, 4.0]])
    d = wall_distances(pts, w)
    # 1 - 0.1; 0.5 - 0.1; inside the band by 0.05; from the end (4, 0): 5 - 0.1, along (3, 4) / 5
    np.testing.assert_allclose(d.signed[:, 0], [0.9, 0.4, -0.05, 4.9], rtol=0, atol=1e-15)
    np.testing.assert_allclose(d.surface[:, 0], [[1.0, 0.1], [1.0, -0.1], [1.0, 0.1], [4.06, 0.08]], atol=1e-15)


def test_what_an_agent_perceives_is_on_the_walls_side():
    # Outside, the nearest surface point; inside, the exit point mirrored through the agent: at
    # the depth, toward the inside, so that a push away from it leaves the wall.
    w = walls({"shape": "polyline", "points": [[0.0, 0.0], [4.0, 0.0]], "thickness": 0.2},
              {"shape": "polygon", "points": [[10.0, 0.0], [12.0, 0.0], [12.0, 2.0], [10.0, 2.0]]})
    agents = np.array([[[1.0, 0.6], [1.0, 0.05], [10.5, 1.0], [30.0, 0.0]]])
    pos, known = wall_perception(agents, w, 1.0)
    assert known.tolist() == [[[True, False], [True, False], [False, True], [False, False]]]
    np.testing.assert_allclose(pos[0, 0, 0], [1.0, 0.1], atol=1e-15)     # 0.5 m below it
    np.testing.assert_allclose(pos[0, 1, 0], [1.0, 0.0], atol=1e-15)     # exit (1, 0.1) mirrored: 0.05 below
    np.testing.assert_allclose(pos[0, 2, 1], [11.0, 1.0], atol=1e-15)    # exit (10, 1) mirrored: 0.5 inward
    assert not pos[0, 3].any()


def test_a_closed_polyline_is_a_room_not_a_block():
    ring = [*SQUARE, SQUARE[0]]
    room = walls({"shape": "polyline", "points": [[4 * x, 4 * y] for x, y in ring]})
    block = walls({"shape": "polygon", "points": [[4 * x, 4 * y] for x, y in SQUARE]})
    p = np.array([[2.0, 1.0]])
    assert wall_distances(p, room).signed[0, 0] == 1.0          # inside the room: 1 m from its wall
    assert wall_distances(p, block).signed[0, 0] == -1.0        # inside the block: 1 m deep


def test_a_concave_polygon():
    # an L: the notch (1.5, 1.5) is outside, 0.5 from both inner edges; the first of them
    # (segment 2, from (2, 1) to (1, 1)) gives the nearest point (1.5, 1)
    ell = walls({"shape": "polygon", "points": [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]]})
    d = wall_distances(np.array([[1.5, 1.5], [0.5, 1.5]]), ell)
    assert d.signed[0, 0] == 0.5 and d.segment[0, 0] == 2
    np.testing.assert_array_equal(d.surface[0, 0], [1.5, 1.0])
    assert d.signed[1, 0] == -0.5                               # inside the upright bar


# --- properties against shapely -------------------------------------------------------------

coord = st.floats(-5, 5, allow_nan=False, width=32).map(float)
point = st.tuples(coord, coord)


@st.composite
def a_wall(draw):
    shape = draw(st.sampled_from(["polyline", "polygon"]))
    pts = draw(st.lists(point, min_size=2 if shape == "polyline" else 3, max_size=7, unique=True))
    thickness = draw(st.sampled_from([0.0, 0.0, 0.3, 1.0]))
    geom = shapely.LineString(pts) if shape == "polyline" else shapely.Polygon(pts)
    if shape == "polygon" and (not geom.is_valid or geom.area < 1e-3):
        shape, geom = "polyline", shapely.LineString(pts)             # a self-crossing ring: a line instead
    return {"shape": shape, "points": [list(p) for p in pts], "thickness": thickness}, geom


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(a_wall(), st.lists(point, min_size=1, max_size=20))
def test_the_nearest_wall_point_is_on_the_wall_and_nothing_is_nearer(wall, pts):
    spec, geom = wall
    w = walls(spec)
    h = spec["thickness"] / 2
    p = np.array(pts)
    d = wall_distances(p, w)
    line = geom.boundary if spec["shape"] == "polygon" else geom
    for k, q in enumerate(pts):
        P = shapely.Point(q)
        centre = line.distance(P)                                  # GEOS: to the centreline
        inside = spec["shape"] == "polygon" and geom.contains(P)
        expect = -(centre + h) if inside else centre - h
        assert d.signed[k, 0] == pytest.approx(expect, abs=1e-9)
        e = d.surface[k, 0]
        # the surface point is |signed| from the point
        assert math.dist(e, q) == pytest.approx(abs(expect), abs=1e-9)
        if expect >= 0:
            # outside: it is on the surface (h from the centreline), and no point of the wall is
            # nearer (GEOS's buffer of the wall: a polygon whose round caps are chords, 1e-6 h inside)
            assert line.distance(shapely.Point(e)) == pytest.approx(h, abs=1e-9)
            solid = geom.buffer(h, quad_segs=256) if h > 0 else geom
            assert abs(solid.distance(P) - expect) <= 1e-5 * h + 1e-9


@settings(max_examples=100, deadline=None)
@given(st.lists(a_wall(), min_size=1, max_size=4), st.lists(point, min_size=1, max_size=40),
       st.floats(0.0, 4.0))
def test_the_index_finds_what_the_dense_search_finds(wall_list, pts, radius):
    w = walls(*(spec for spec, _ in wall_list))
    p = np.array(pts)
    dense = wall_pairs(p, w, radius, method="dense")
    index = wall_pairs(p, w, radius, method="index")
    for name in ("point", "wall", "segment"):
        np.testing.assert_array_equal(getattr(dense, name), getattr(index, name), err_msg=name)
    np.testing.assert_array_equal(dense.signed, index.signed)
    np.testing.assert_array_equal(dense.surface, index.surface)
    for m in ("dense", "index"):
        near, which = nearest_wall(p, w, method=m)
        np.testing.assert_array_equal(near, wall_distances(p, w).signed.min(axis=1))
        np.testing.assert_array_equal(which, wall_distances(p, w).signed.argmin(axis=1))


def test_the_index_finds_points_deep_inside_a_large_polygon():
    # a disc of radius 10 as a 256-gon (segments 0.25 m: small grid cells): points 5 m inside are
    # far from every segment (radius 1), found on its box; one outside near it, one far
    a = 2 * np.pi * np.arange(256) / 256
    disc = np.stack([10 * np.cos(a), 10 * np.sin(a)], axis=1).tolist()
    w = walls({"shape": "polygon", "points": disc}, {"points": [[30.0, 0.0], [31.0, 0.0]]})
    p = np.array([[5.0, 0.0], [0.0, 0.0], [0.0, 9.5], [25.0, 25.0], [30.5, 0.5], [10.5, 0.0]])
    dense, index = (wall_pairs(p, w, 1.0, method=m) for m in ("dense", "index"))
    assert dense.point.tolist() == [0, 1, 2, 4, 5]
    # inside a regular 256-gon of circumradius 10 (apothem 10 cos(pi / 256)), on vertex rays: the
    # nearest edge's line is at cos(pi / 256) times the distance to the circle
    np.testing.assert_allclose(dense.signed[:3], -np.cos(np.pi / 256) * np.array([5.0, 10.0, 0.5]), rtol=0, atol=1e-12)
    for name in ("point", "wall", "segment", "signed", "surface"):
        np.testing.assert_array_equal(getattr(dense, name), getattr(index, name), err_msg=name)
    # and the last answer kept for the same points is not given for other points
    moved = p + [0.0, 4.6]
    again = wall_pairs(moved, w, 1.0, method="index")
    np.testing.assert_array_equal(again.signed, wall_pairs(moved, w, 1.0, method="dense").signed)


def test_the_index_on_many_segments_and_points():
    rng = np.random.default_rng(3)
    specs = [{"shape": "polygon", "points": (c + np.array(SQUARE) * 0.8).tolist()}
             for c in rng.uniform(-40, 40, (60, 2))]
    specs += [{"shape": "polyline", "points": rng.uniform(-40, 40, (12, 2)).tolist(), "thickness": 0.2}]
    w = make_walls(specs)
    p = rng.uniform(-45, 45, (3000, 2))
    dense, index = (wall_pairs(p, w, 1.5, method=m) for m in ("dense", "index"))
    assert len(dense) > 100
    for name in ("point", "wall", "segment", "signed", "surface"):
        np.testing.assert_array_equal(getattr(dense, name), getattr(index, name), err_msg=name)


# --- configuration --------------------------------------------------------------------------


def base(**more):
    raw = scenario_to_dict(rf.load_scenario("paper-linear", {"simulation.duration": 2.0}))
    raw.update(more)
    return raw


@pytest.mark.parametrize("wall, message", [
    ({"points": [[0, 0]]}, "walls[0].points must be a list of at least 2 [x, y] points; got [[0, 0]]"),
    ({"shape": "polygon", "points": [[0, 0], [1, 0]]},
     "walls[0].points must list at least 3 [x, y] points for shape 'polygon'; got [[0.0, 0.0], [1.0, 0.0]]"),
    ({"points": [[0, 0], [1, 0], [1, 0]]},
     "walls[0].points must have no two consecutive equal points; got [1.0, 0.0] at 1 and 2"),
    ({"shape": "polygon", "points": [[0, 0], [1, 1], [2, 2]]}, "walls[0].points must enclose an area"),
    ({"shape": "box", "points": [[0, 0], [1, 0]]}, "walls[0].shape must be one of polyline, polygon; got 'box'"),
    ({"points": [[0, 0], [1, 0]], "thickness": -1}, "walls[0].thickness must be >= 0; got -1"),
    ({"points": [[0, 0], [1, 0]], "thick": 1}, "unknown key 'walls[0].thick'; did you mean 'thickness'?"),
    ({"thickness": 0.1}, "walls[0].points must list at least 2 [x, y] points for shape 'polyline'; got []"),
])
def test_bad_walls_are_one_line_errors_naming_the_field(wall, message):
    assert message in one_line_error(parse_scenario, base(walls=[wall]))


def test_walls_round_trip_through_the_resolved_file():
    import tomllib

    raw = base(walls=[{"shape": "polygon", "points": SQUARE, "thickness": 0.1},
                      {"points": [[0, 5], [3, 5], [3, 8]]}])
    s = parse_scenario(raw)
    again = parse_scenario(tomllib.loads(dumps(s)))
    assert again == s and again.walls[1].shape == "polyline" and again.walls[0].collision_radius == 0.1
    # and an override reaches a wall's key
    assert with_overrides(s, {"walls[1].thickness": 0.5}).walls[1].thickness == 0.5


def test_shapely_geometries_are_walls():
    s = rf.load_scenario("paper-linear", {"simulation.duration": 1.0})
    geoms = (shapely.Polygon(SQUARE), shapely.LineString([(0, 3), (4, 3)]),
             shapely.MultiLineString([[(5, 5), (6, 5)], [(7, 7), (8, 8)]]))
    s2 = s.replace(walls=geoms)
    assert [w.shape for w in s2.walls] == ["polygon", "polyline", "polyline", "polyline"]
    np.testing.assert_array_equal(s2.walls[0].points, SQUARE)      # the closing point dropped
    model = build_model(s2)
    assert model.walls.count == 4 and model.walls.n_segments == 4 + 1 + 1 + 1
    assert walls_from_geometry(shapely.LinearRing(SQUARE))[0]["points"][-1] == [0.0, 0.0]
    with pytest.raises(InputError, match=r"walls\[0\] must be a Polygon without holes \(give its rings as "
                                         r"LinearRings\); got one with 1 hole$"):
        s.replace(walls=(shapely.Polygon(shapely.box(0, 0, 4, 4).exterior, [shapely.box(1, 1, 2, 2).exterior]),))
    with pytest.raises(InputError, match=r"walls\[0\] must be a shapely LineString, LinearRing or Polygon, or a "
                                         r"collection of them; got Point$"):
        s.replace(walls=(shapely.Point(0, 0),))
    with pytest.raises(InputError, match=r"walls\[1\] must be a \[\[walls\]\] table, a WallConfig or a shapely "
                                         r"geometry; got 3"):
        s.replace(walls=(shapely.Point(0, 0).buffer(1), 3))


# --- the run: perception, metrics, engines ----------------------------------------------------


def corridor(law="paper", **over):
    """The paper's formation (its slots y from -2.2 to 0.2 m) walking along +x between two walls
    5.4 m apart (surfaces at y = 1.7 and -3.7)."""
    raw = base(walls=[{"points": [[-6.0, 1.8], [12.0, 1.8]], "thickness": 0.2},
                      {"points": [[-6.0, -3.8], [12.0, -3.8]], "thickness": 0.2}],
               obstacles=[])
    raw["simulation"]["duration"] = over.pop("duration", 30.0)
    raw["leader"] = {"motion": "constant_velocity", "velocity": [0.2, 0.0], "start_time": 0.0}
    raw["avoidance"] = {"law": law}
    s = parse_scenario(raw)
    return with_overrides(s, over) if over else s


def test_every_law_perceives_the_walls_as_obstacles_at_rest():
    s = corridor()
    model = build_model(s)
    state = initial_state(model)
    obs = np.zeros((1, 0, 2))
    _, per = sensing_stage(state, model, np.random.default_rng(0), 0.0, obs, obs)
    assert isinstance(per, Perception) and per.walls == 2 and per.known.shape == (1, 5, 2)
    p = state.positions[0]
    # known exactly where the signed distance is within R (agents at y = 1 are 0.7 m from the upper
    # wall's surface, those at y = -2 are 1.7 m from the lower one's)
    R = s.sensing.detection_radius
    signed = wall_distances(p, model.walls).signed
    np.testing.assert_array_equal(per.known[0], signed <= R)
    assert not per.velocity.any()
    assert per.without_walls().known.shape == (1, 5, 0)


@pytest.mark.parametrize("search", ["dense", "tree"])
def test_the_pair_perception_carries_the_walls_too(search):
    s = corridor(**{"simulation.neighbor_search": search})
    model = build_model(s)
    state = initial_state(model)
    obs = np.zeros((1, 0, 2))
    _, per = sensing_stage(state, model, np.random.default_rng(0), 0.0, obs, obs)
    dense = per.dense() if hasattr(per, "dense") else per
    assert dense.walls == 2
    ref = wall_perception(state.positions, model.walls, s.sensing.detection_radius)
    np.testing.assert_array_equal(dense.known, ref[1])
    np.testing.assert_array_equal(np.where(dense.known[..., None], dense.position, 0.0), ref[0])


def test_the_wall_metrics_by_hand():
    # one agent, one wall: the x axis from 0 to 10, 0.5 thick (h = 0.25), contact below 0.25
    # from its surface (numbers exact in binary, so the boundary is exactly on it)
    w = walls({"points": [[0.0, 0.0], [10.0, 0.0]], "thickness": 0.5, "collision_radius": 0.25})
    ctx = MetricContext(batch=1, n_agents=1, arcs=np.zeros((0, 2), int), link_of_arc=np.zeros(0, int), n_links=0,
                        dt=0.5, obstacle_radius=[], agent_radius=0.1, protection_radius=1.0, settle_tolerance=0.1,
                        restore_tolerance=0.1, walls=w, link_pairs=np.zeros((0, 2), int))
    m = Metrics(ctx, DEFAULT_METRICS)
    #   k  y       signed          contact (< 0.25)
    #   0  2.0     1.75            no
    #   1  0.5     0.25 exactly    no (strict)
    #   2  1.0     0.75            no
    #   3  0.375   0.125           onset 1
    #   4  0.125   -0.125          still (inside the wall's band)
    #   5  1.0     0.75            no
    #   6  0.25    0.0             onset 2
    ys = [2.0, 0.5, 1.0, 0.375, 0.125, 1.0, 0.25]
    for k, y in enumerate(ys):
        p = np.array([[[5.0, y]]])
        m.update(MetricFrame(t=0.5 * k, positions=p, obstacles=np.zeros((1, 0, 2)), up=np.zeros((1, 0), bool),
                             u_obs=np.zeros((1, 1, 2)), velocity=np.zeros((1, 1, 2)), error=np.zeros((1, 1))))
    d = m.finalize().to_dicts()[0]
    assert d["wall_collisions"] == 2
    assert d["min_wall_clearance"] == -0.125


def test_no_walls_no_wall_metrics():
    r = rf.simulate(rf.load_scenario("paper-linear", {"simulation.duration": 2.0}), record=False)
    assert r.metrics["min_wall_clearance"] is None and r.metrics["wall_collisions"] == 0


@pytest.mark.parametrize("law", ["none", "paper", "apf", "cbf", "orca"])
def test_the_tree_search_equals_the_dense_one_with_walls(law):
    # a block across the lower half of the corridor at x = 3: some agents walk into it
    block = {"walls[1].shape": "polygon", "walls[1].points": [[3.0, -3.0], [3.4, -3.0], [3.4, -0.5], [3.0, -0.5]],
             "walls[1].thickness": 0.0}
    a = rf.simulate(corridor(law, duration=25.0, **block, **{"simulation.neighbor_search": "dense"}), record=False)
    b = rf.simulate(corridor(law, duration=25.0, **block, **{"simulation.neighbor_search": "tree"}), record=False)
    assert a.metrics == b.metrics
    if law == "none":
        assert a.metrics["wall_collisions"] > 0


def test_the_compiled_engine_says_it_has_no_walls():
    model = build_model(corridor())
    assert why_not_compiled(model, batch=1, record=False) == "walls ([[walls]]: the compiled engine has no walls)"
    r = rf.simulate(corridor(duration=2.0), record=False)
    assert r.engine == "numpy" and "walls" in r.engine_note


# --- outputs ----------------------------------------------------------------------------------


def test_the_trajectory_figures_and_report_carry_the_walls(tmp_path):
    from reformation.outputs.figures import save_figures
    from reformation.outputs.frames import wall_outlines, walls_of
    from reformation.outputs.report import pack_trajectory

    r = rf.simulate(corridor(duration=3.0), record=True)
    traj = r.trajectory
    traj.save(tmp_path / "trajectory.npz")
    back = rf.Trajectory.load(tmp_path / "trajectory.npz")
    got = walls_of(back)
    assert len(got) == 2 and all(not solid and thickness == pytest.approx(0.2) for _, solid, thickness in got)
    np.testing.assert_array_equal(got[1][0], [[-6.0, -3.8], [12.0, -3.8]])
    ring = wall_outlines(got)[0]                     # a thick line: its buffer, 0.1 around it
    assert ring[:, 1].max() == pytest.approx(1.9) and ring[:, 0].min() == pytest.approx(-6.1)
    written = save_figures(traj, r.metrics, tmp_path, title="corridor")
    assert {p.name for p in written} >= {"snapshots.png", "clearance.png"}
    data = pack_trajectory(back)
    assert len(data["walls"]) == 2 and data["walls"][0]["fill"]
    # a run without walls has none
    plain = rf.simulate(rf.load_scenario("paper-linear", {"simulation.duration": 1.0}), record=True).trajectory
    assert walls_of(plain) == [] and "wall_points" not in plain


def test_the_animation_draws_the_walls():
    from reformation.outputs.animation import Animator

    r = rf.simulate(corridor(duration=2.0), record=True)
    renderer = Animator(r.trajectory)
    assert renderer.wall_clearance is not None and renderer.wall_clearance.shape == (len(r.trajectory.t),)
    image = renderer.render(0)
    assert image.ndim == 3 and image.shape[2] == 3
