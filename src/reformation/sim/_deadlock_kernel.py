"""``deadlocked_agents`` on recorded positions, compiled (numba): the compiled engine's own
rule (:func:`reformation.sim._kernel.deadlock_step`, which its kernel applies frame by frame)
over a whole trajectory, for checking it against :mod:`reformation.metrics.deadlock`."""

from __future__ import annotations

import numpy as np
from numba import njit

from reformation.sim._kernel import deadlock_step

# numba's disk cache sees this file's text only: the lines below change with the sources of
# _jit.py and _kernel.py (tests/test_kernel_cache.py), so that a change there recompiles this
# module's kernels.
# numba cache: compiled with reformation.sim._jit sha256 876f11098b4aaea4
# numba cache: compiled with reformation.sim._kernel sha256 30f616363ab0b8fb


@njit(cache=True, nogil=True, error_model='numpy')
def deadlocked(traj, ref, window, distance, progress, out):
    """``out[b]`` = the agents of episode ``b`` deadlocked at some frame: ``traj`` ``(B, T, N, 2)``
    positions, ``ref`` ``(T, N, 2)`` the references."""
    B, T, N = traj.shape[0], traj.shape[1], traj.shape[2]
    for b in range(B):
        count = 0
        for i in range(N):
            peak = np.nan
            since = 0
            px = py = 0.0
            dead = False
            for k in range(T):
                peak, since, px, py, now = deadlock_step(k, traj[b, k, i, 0], traj[b, k, i, 1], ref[k, i, 0],
                                                         ref[k, i, 1], distance, distance * distance, progress,
                                                         window, peak, since, px, py)
                dead = dead or now
            if dead:
                count += 1
        out[b] = count
