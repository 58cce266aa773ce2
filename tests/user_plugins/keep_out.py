"""``keep_out``: push each agent radially away from every known obstacle within ``radius``.

For agent ``i`` and each obstacle ``o`` it knows, with ``X = p_i - p_o`` (agent minus
obstacle), ``d = |X|`` and ``e = X / d``:

    u_o = gain * (radius - d) / radius * e     for d < radius, else 0
    u   = sum_o u_o

The push is a velocity (m/s) added to the agent's nominal one; it is ``gain`` at the
obstacle's centre and falls linearly to zero at ``radius``. An agent exactly on an obstacle
(``d = 0``) gets no push from it: no direction is defined there.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reformation.avoidance.base import AvoidanceLaw
from reformation.config.validation import number

__all__ = ["KeepOutLaw"]


@dataclass(frozen=True)
class KeepOutLaw(AvoidanceLaw):
    """Radial keep-out push, linear in the depth of penetration (module docstring).

    Parameters
    ----------
    radius : float
        ``> 0``, m: the distance from an obstacle beyond which it is ignored.
    gain : float
        ``> 0``, m/s: the push at the obstacle's centre.
    """

    radius: float = field(default=0.5, metadata={"rule": number(gt=0)})
    gain: float = field(default=0.5, metadata={"rule": number(gt=0)})

    reference = "docs/extending.md, worked example 1"
    rotation_equivariant = True         # built from |X| and X alone: check_law tests it

    def __call__(self, agent_pos, nominal_vel, perception):
        # agent_pos (B, N, 2); perception.position (B, N, M, 2), perception.known (B, N, M)
        X = agent_pos[:, :, None, :] - perception.position              # (B, N, M, 2), away from o
        d = np.hypot(X[..., 0], X[..., 1])                               # (B, N, M)
        e = X / np.where(d > 0, d, 1.0)[..., None]                       # unit vector; 0 where d = 0
        magnitude = self.gain * (self.radius - d) / self.radius          # (B, N, M), < 0 beyond radius
        acting = perception.known & (d < self.radius)
        return np.where(acting[..., None], magnitude[..., None] * e, 0.0).sum(axis=2)   # (B, N, 2)
