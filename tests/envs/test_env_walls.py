"""Walls in the learning environments' observations: the S nearest perceived wall points
within the detection radius, nearest first, relative position and a mask (docs/envs.md),
against values worked out by hand; the observation space holds every observation."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

import reformation as rf  # noqa: E402
from reformation.config.scenario import parse_scenario  # noqa: E402
from reformation.envs import ENV_ID, FormationBatch, parallel_env  # noqa: E402

from errors import one_line_error  # noqa: E402


def scene(positions, walls, *, obstacles=(), duration=2.0):
    """Agents standing still (no leader motion, no avoidance) among walls; R = 1.5 m."""
    n = len(positions)
    return parse_scenario({
        "simulation": {"dt": 0.1, "duration": duration},
        "agents": {"positions": positions, "offsets": [[float(i), 0.0] for i in range(n)], "leader": 1},
        "formation": {"adjacency": [[0] * n] + [[1] + [0] * (n - 1) for _ in range(n - 1)]},
        "sensing": {"detection_radius": 1.5, "sampling_period": 0.1},
        "avoidance": {"law": "none"},
        "topology": {"comm_range": 10.0},
        "walls": walls,
        "obstacles": list(obstacles),
    })


# wall 0: a line y = 1 (thickness 0.2: its surface at y = 0.9) from x = -5 to 5
# wall 1: a solid square [2, 3] x [-0.5, 0.5], no thickness
# wall 2: a line x = -1.2, y from -5 to 5 (surface at x = -1.1 with thickness 0.2)
# wall 3: far away, never within R
WALLS = [
    {"shape": "polyline", "points": [[-5.0, 1.0], [5.0, 1.0]], "thickness": 0.2},
    {"shape": "polygon", "points": [[2.0, -0.5], [3.0, -0.5], [3.0, 0.5], [2.0, 0.5]]},
    {"shape": "polyline", "points": [[-1.2, -5.0], [-1.2, 5.0]], "thickness": 0.2},
    {"shape": "polyline", "points": [[50.0, 50.0], [60.0, 50.0]]},
]


def test_wall_slots_by_hand():
    # agent 1 at (0, 0): wall 0 at 0.9 (q = (0, 0.9)), wall 2 at 1.1 (q = (-1.1, 0)), wall 1 at 2 > R, wall 3 far
    # agent 2 at (1.5, 0): wall 1 at 0.5 (q = (2, 0)), wall 0 at 0.9 (q = (1.5, 0.9)), wall 2 at 2.6 > R
    core = FormationBatch(scene([[0.0, 0.0], [1.5, 0.0]], WALLS), 1)
    assert core.wall_slots == 4                                   # four walls: four slots (the default, at most 4)
    obs = core.reset()
    assert obs.shape == (1, 2, 4 + 5 * 1 + 0 + 3 * 4) == (1, 2, core.obs_dim)
    walls = obs[0, :, 9:].reshape(2, 4, 3)
    np.testing.assert_allclose(walls[0], [[0.0, 0.9, 1.0], [-1.1, 0.0, 1.0], [0, 0, 0], [0, 0, 0]], atol=1e-6)
    np.testing.assert_allclose(walls[1], [[0.5, 0.0, 1.0], [0.0, 0.9, 1.0], [0, 0, 0], [0, 0, 0]], atol=1e-6)


def test_fewer_slots_keep_the_nearest_and_no_walls_no_slots():
    core = FormationBatch(scene([[0.0, 0.0], [1.5, 0.0]], WALLS), 1, wall_slots=1)
    obs = core.reset()
    assert core.obs_dim == 4 + 5 + 3
    np.testing.assert_allclose(obs[0, :, 9:], [[0.0, 0.9, 1.0], [0.5, 0.0, 1.0]], atol=1e-6)
    plain = FormationBatch(scene([[0.0, 0.0], [1.5, 0.0]], []), 1)
    assert plain.wall_slots == 0 and plain.obs_dim == 9            # without walls: the observation of before
    assert FormationBatch(scene([[0.0, 0.0], [1.5, 0.0]], WALLS * 2), 1).wall_slots == 4   # 8 walls: at most 4


def test_walls_come_after_the_obstacles_and_inside_a_wall_the_mirrored_point():
    # an agent inside the band of wall 0 (at y = 0.95, the band is 0.9..1.1): it perceives q = 2 p - e,
    # e = c + h (p - c) / d = (0, 1) + 0.1 (0, -1) = (0, 0.9), the surface it leaves by most directly
    # (0.05 away): q = (0, 1.0), relative (0, +0.05), on the wall's side (away from q is out of the wall)
    obstacle = {"motion": "static", "position": [0.0, -1.0]}
    core = FormationBatch(scene([[0.0, 0.95], [1.5, 0.0]], WALLS[:1], obstacles=[obstacle]), 1,
                          terminate_on_collision=False)
    obs = core.reset()
    assert core.obs_dim == 4 + 5 + 5 + 3
    np.testing.assert_allclose(obs[0, 0, 14:], [0.0, 0.05, 1.0], atol=1e-6)
    np.testing.assert_allclose(obs[0, 1, 14:], [0.0, 0.9, 1.0], atol=1e-6)


def test_a_wall_slot_is_what_the_laws_perceive():
    from reformation.core.walls import wall_perception

    s = scene([[0.0, 0.0], [1.5, 0.0]], WALLS)
    core = FormationBatch(s, 1)
    core.reset()
    q, known = wall_perception(core.state.positions, core.model.walls, 1.5)
    obs = core.observe()[0, :, 9:].reshape(2, 4, 3)
    for i in range(2):
        seen = sorted((float(np.hypot(*(q[0, i, w] - core.state.positions[0, i]))), w) for w in np.flatnonzero(known[0, i]))
        for slot, (_, w) in enumerate(seen):
            np.testing.assert_allclose(obs[i, slot, :2], q[0, i, w] - core.state.positions[0, i], atol=1e-6)
        assert obs[i, :, 2].tolist() == [1.0] * len(seen) + [0.0] * (4 - len(seen))


def test_bad_wall_slots_is_one_line():
    for bad in (-1, 1.5, True):
        msg = one_line_error(lambda: FormationBatch(scene([[0.0, 0.0], [1.5, 0.0]], WALLS), 1, wall_slots=bad))
        assert "wall_slots must be an integer >= 0" in msg and repr(bad) in msg


@pytest.mark.parametrize("name", ["corridor", "doorway"])
def test_the_observation_space_holds_every_observation_and_the_masks_are_flags(name):
    env = gym.make(ENV_ID, scenario=name)
    obs, _ = env.reset(seed=0)
    core = env.unwrapped.core
    S, start = core.wall_slots, 4 + 5 * core.k_slots + 5 * core.n_obstacles
    assert S == 2 if name == "corridor" else S >= 1
    seen = 0
    done = False
    while not done:
        assert env.observation_space.contains(obs)
        w = obs[:, start:].reshape(core.n_agents, S, 3)
        assert set(np.unique(w[..., 2]).tolist()) <= {0.0, 1.0}
        assert (np.hypot(w[..., 0], w[..., 1]) <= 1.5 + 1e-6).all()              # within R
        assert (w[..., :2][w[..., 2] == 0] == 0).all()                           # empty slots zero
        seen += int(w[..., 2].sum())
        obs, _, term, trunc, _ = env.step(np.zeros((core.n_agents, 2), np.float32))
        done = term or trunc
    assert seen > 0                                                 # the corridor's walls are seen all along
    par = parallel_env(name, overrides={"simulation.duration": 1.0})
    o, _ = par.reset(seed=0)
    assert all(par.observation_space(a).contains(o[a]) for a in par.agents)
