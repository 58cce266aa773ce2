"""The compiled engine's numba pipeline (reformation.sim._jit): numba's own, less five passes."""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.core import typed_passes, untyped_passes

from reformation.sim._jit import UNNEEDED, LeanPipeline


def _passes_run(dispatcher) -> set[str]:
    times = dispatcher.overloads[dispatcher.signatures[0]].metadata["pipeline_times"]
    return {key.split("_", 1)[1] for stage in times.values() for key in stage}


def test_the_lean_pipeline_runs_numbas_passes_less_the_five():
    """Every name in UNNEEDED is a pass of this numba (a rename would leave it in, silently
    slower), and a function compiled with LeanPipeline runs every pass of numba's default
    pipeline except those, with the same result."""
    classes = {getattr(untyped_passes, name, None) or getattr(typed_passes, name) for name in UNNEEDED}
    assert len(classes) == 5

    def total(a):
        s = 0.0
        for x in a:
            s += x
        return s

    lean, full = njit(pipeline_class=LeanPipeline)(total), njit(total)
    a = np.arange(4.0)
    assert lean(a) == full(a) == 6.0
    assert _passes_run(full) - _passes_run(lean) == {c._name for c in classes}
    assert _passes_run(lean) <= _passes_run(full)


def test_every_kernel_of_the_compiled_engine_compiles_with_it():
    """The scalar kernel, the lane kernel and every helper of theirs use LeanPipeline (one
    left on numba's default would compile, only slower: no other test would notice)."""
    from numba.core.registry import CPUDispatcher

    from reformation.sim import _kernel, _lanes

    found = {}
    for module in (_kernel, _lanes):
        for name, obj in vars(module).items():
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == module.__name__:
                found[f"{module.__name__}.{name}"] = obj._compiler.pipeline_class
    assert {"reformation.sim._kernel.run_episodes", "reformation.sim._lanes.run_lanes",
            "reformation.sim._kernel.push_select"} <= set(found)
    assert {name for name, pipeline in found.items() if pipeline is not LeanPipeline} == set()
