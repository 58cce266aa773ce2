"""``deadlocked_agents`` on recorded positions, compiled (numba): the rule of
:mod:`reformation.metrics.deadlock` frame by frame, for the compiled engine (whose kernel
records the positions and computes the other default metrics itself)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, error_model='numpy')
def deadlocked(traj, ref, window, distance, progress, out):
    """``out[b]`` = the agents of episode ``b`` deadlocked at some frame: ``traj`` ``(B, T, N, 2)``
    positions, ``ref`` ``(T, N, 2)`` the references (the same operations, in the same order, as
    :class:`reformation.metrics.deadlock.Deadlock`)."""
    B, T, N = traj.shape[0], traj.shape[1], traj.shape[2]
    for b in range(B):
        count = 0
        for i in range(N):
            peak = np.nan
            since = 0
            px = py = 0.0
            dead = False
            for k in range(T):
                x, y = traj[b, k, i, 0], traj[b, k, i, 1]
                dx = x - ref[k, i, 0]
                dy = y - ref[k, i, 1]
                d = math.sqrt(dx * dx + dy * dy)
                if d > distance:
                    mx, my = x - px, y - py
                    if math.isnan(peak) or d < peak - progress or math.sqrt(mx * mx + my * my) > distance:
                        peak = d
                        since = k
                        px, py = x, y
                    elif d > peak:
                        peak = d
                    if k - since >= window:
                        dead = True
                else:
                    peak = np.nan
            if dead:
                count += 1
        out[b] = count
