"""Shared test setup: the tests folder on sys.path (for ``degenerate``), a seeded RNG,
and a Hypothesis profile without per-example deadlines (2-core CI machines are slow to
warm up numpy; a deadline failure there says nothing about the code); ``HYPOTHESIS_PROFILE=mutation``
skips shrinking (mutation runs only need to know that a test fails); SIGINT's default handler
restored where the suite was started with SIGINT ignored."""

from __future__ import annotations

import os
import signal
import sys
import threading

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

# A suite started in the background of a shell without job control (`pytest &` in a script)
# has SIGINT ignored, and so would every command the interrupt tests start: Python installs
# no KeyboardInterrupt handler where SIGINT is ignored at its start, so the Ctrl-C they send
# would do nothing and the 1e5-second runs they interrupt would go on. A handler (unlike an
# ignore) is reset to the default in a started program, as in a suite run in the foreground.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN and threading.current_thread() is threading.main_thread():
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh generator with a fixed seed, so every random test input is reproducible."""
    return np.random.default_rng(20240614)
