"""Shared test setup: the tests folder on sys.path (for ``degenerate``), a seeded RNG,
and a Hypothesis profile without per-example deadlines (2-core CI machines are slow to
warm up numpy; a deadline failure there says nothing about the code); ``HYPOTHESIS_PROFILE=mutation``
skips shrinking (mutation runs only need to know that a test fails)."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest
from hypothesis import Phase, settings

_HERE = os.path.dirname(os.path.abspath(__file__))
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

settings.register_profile("reformation", deadline=None)
# for mutation runs: a failing example is reported as found, without shrinking it
settings.register_profile("mutation", deadline=None, phases=[Phase.explicit, Phase.reuse, Phase.generate])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "reformation"))


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh generator with a fixed seed, so every random test input is reproducible."""
    return np.random.default_rng(20240614)
