"""One size policy: where each dense path gives way to its sparse or KD-tree twin.

Both paths of each pair give the same results (tests compare them bit for bit or to
rounding); the thresholds only pick the faster one, and each was measured on this
project's benchmarks (``benchmarks/``, ``docs/performance.md``). Read them here, not as
copies: code reads ``sizes.NAME`` at call time, so a test may monkeypatch one.

=============================  ======  ====================================================
name                           value   what switches
=============================  ======  ====================================================
``TREE_MIN_PAIRS``             20,000  agent-obstacle / agent-agent pair searches (sensing,
                                       metrics, open-trust admission) take a KD-tree from
                                       ``n_a * n_b`` candidate pairs (``neighbor_search =
                                       "auto"``)
``ORCA_TREE_MIN_AGENTS``       48      ORCA finds neighbours by KD-tree above this many agents
``CONSENSUS_DENSE_MAX_AGENTS`` 32      eq. (2) as one dense ``(B, N, N)`` product up to this
                                       many agents, sparse above
``DENSE_CHECK_MAX_AGENTS``     1,000   graph checks: networkx reachability, the exact
                                       spectral step bound (a dense eigen-solve) and
                                       Theorem 2 up to this many agents; breadth-first
                                       search and Gershgorin's bound above
=============================  ======  ====================================================
"""

from __future__ import annotations

__all__ = ["TREE_MIN_PAIRS", "ORCA_TREE_MIN_AGENTS", "CONSENSUS_DENSE_MAX_AGENTS", "DENSE_CHECK_MAX_AGENTS",
           "use_tree"]

TREE_MIN_PAIRS = 20_000
ORCA_TREE_MIN_AGENTS = 48
CONSENSUS_DENSE_MAX_AGENTS = 32
DENSE_CHECK_MAX_AGENTS = 1000


def use_tree(mode: str, n_a: int, n_b: int) -> bool:
    """Whether ``mode`` (``"dense"``, ``"tree"`` or ``"auto"``) takes the tree for an
    ``n_a x n_b`` search."""
    if mode == "auto":
        return n_a * n_b >= TREE_MIN_PAIRS
    return mode == "tree"
