"""The vectorised sign laws against the per-agent Python reference in benchmarks/."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from reference_paper_law import paper_push  # noqa: E402

from reformation.avoidance import make_law  # noqa: E402
from reformation.core.sensing import Perception  # noqa: E402


def _case(seed, B=3, N=6, M=4):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1, 1, (B, N, 2))
    v = rng.normal(0, 0.3, (B, N, 2))
    op = a[:, :, None] + rng.uniform(-1, 1, (B, N, M, 2))
    ov = rng.normal(0, 0.2, (B, N, M, 2))
    known = rng.random((B, N, M)) < 0.8
    # degenerate entries: agent on the obstacle, zero and vertical relative velocity, head-on
    op[0, 0, 0] = a[0, 0]
    ov[0, 1, 0] = v[0, 1]
    ov[0, 2, 0] = v[0, 2] - np.array([0.0, 0.4])
    op[1, 0, 0] = a[1, 0] + 0.5 * (v[1, 0] - ov[1, 0, 0])
    return a, v, op, ov, known


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("name", ["paper", "corrected"])
@pytest.mark.parametrize("gate", [True, False])
def test_vectorised_law_matches_reference(seed, name, gate):
    a, v, op, ov, known = _case(seed)
    law = make_law(name, {"approach_gate": gate})
    fast = law(a, v, Perception(op, ov, known))
    slow = np.array(paper_push(a, v, op, ov, known, approach_gate=gate, corrected=(name == "corrected")))
    np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12)
