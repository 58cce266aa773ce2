"""A plain per-agent Python implementation of the paper's law (eqs. 4-8, Algorithm 1).

Slow and obviously correct, one agent and one obstacle at a time: the reference that the
vectorised `reformation.avoidance.sign_laws` is tested against (tests/test_reference_law.py)
and the peer it is timed against (benchmarks/bench_episodes.py).
"""

from __future__ import annotations

import math


def _sgn(x: float) -> float:
    return 1.0 if x >= 0 else -1.0          # sgn(0) := +1


def paper_push(agent_pos, nominal_vel, obs_pos, obs_vel, known, *, gain=0.5, protection_radius=0.8,
               min_axis_distance=0.5, approach_gate=True, corrected=False):
    """Nested lists or arrays: agent_pos[b][i] = (x, y); obs_pos[b][i][o]; known[b][i][o].
    Returns pushes as nested lists [b][i] = [ux, uy]."""
    out = []
    for b in range(len(agent_pos)):
        rows = []
        for i in range(len(agent_pos[b])):
            ux = uy = 0.0
            px_i, py_i = agent_pos[b][i]
            vx_i, vy_i = nominal_vel[b][i]
            for o in range(len(obs_pos[b][i])):
                if not known[b][i][o]:
                    continue
                Px, Py = obs_pos[b][i][o][0] - px_i, obs_pos[b][i][o][1] - py_i
                Vx, Vy = vx_i - obs_vel[b][i][o][0], vy_i - obs_vel[b][i][o][1]
                speed = math.hypot(Vx, Vy)
                if speed <= 1e-12:
                    continue                                  # no relative motion: no threat
                d_m = abs(Px * Vy - Py * Vx) / speed          # eq. (5) as a cross product
                if d_m > protection_radius:
                    continue
                if approach_gate and Px * Vx + Py * Vy <= 0:
                    continue
                s = _sgn(Vx * Py - Vy * Px)                   # the avoiding sign of eq. (7)
                if corrected:
                    H, J = _sgn(Vy), _sgn(Vx)
                else:
                    H, J = _sgn(Px * Vx * Vy), _sgn(Py * Vy * Vx)   # eq. (8)
                ux += gain * (s * H) / max(abs(Px), min_axis_distance)   # eq. (4), q-clipped
                uy += gain * (-s * J) / max(abs(Py), min_axis_distance)
            rows.append([ux, uy])
        out.append(rows)
    return out
