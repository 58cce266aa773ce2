"""A shared collection of degenerate cases, used by several test modules.

Notation as in docs/paper.md: ``P = p_o - p_i`` (obstacle minus agent), ``V = v_i - v_o``.
Each avoidance case is ``(id, P, V)``; the ids are used as pytest parameter ids.
"""

from __future__ import annotations

import numpy as np

# (id, P, V): relative position and relative velocity of one agent-obstacle pair.
PV_CASES = [
    ("P=0 (agent on obstacle)", (0.0, 0.0), (1.0, 0.5)),
    ("P=0 and V=0", (0.0, 0.0), (0.0, 0.0)),
    ("V=0 (no relative motion)", (0.3, -0.2), (0.0, 0.0)),
    ("V vertical (V_x=0)", (0.1, 0.5), (0.0, 1.0)),
    ("V vertical downward", (0.1, -0.5), (0.0, -1.0)),
    ("V horizontal (V_y=0)", (0.5, 0.1), (1.0, 0.0)),
    ("head-on diagonal", (0.5, 0.5), (1.0, 1.0)),
    ("head-on on x axis", (0.5, 0.0), (1.0, 0.0)),
    ("head-on on y axis", (0.0, -0.5), (0.0, -1.0)),
    ("receding behind", (-0.5, 0.0), (1.0, 0.0)),
    ("P on y axis, V diagonal", (0.0, 0.4), (1.0, 1.0)),
    ("negative zeros", (-0.0, -0.0), (-0.0, 1.0)),
    ("tiny V", (0.5, 0.0), (1e-13, 0.0)),
    ("tiny P", (1e-13, -1e-13), (1.0, 0.5)),
    ("subnormal", (5e-324, 5e-324), (5e-324, -5e-324)),
    ("large", (1e150, -1e150), (1e150, 1e150)),
]


def pv_arrays():
    """All cases stacked: ``P`` and ``V`` of shape ``(C, 2)``."""
    P = np.array([c[1] for c in PV_CASES], float)
    V = np.array([c[2] for c in PV_CASES], float)
    return P, V


# Arc lists (receiver i, sender j) for the formation kernel, with their agent counts.
ARC_CASES = [
    ("no arcs", 3, np.zeros((0, 2), dtype=np.intp)),
    ("single agent, no arcs", 1, np.zeros((0, 2), dtype=np.intp)),
    ("one arc", 2, np.array([[0, 1]], dtype=np.intp)),
    ("repeated receiver", 4, np.array([[0, 1], [0, 2], [0, 3]], dtype=np.intp)),
    ("duplicate arc", 2, np.array([[0, 1], [0, 1]], dtype=np.intp)),
]
