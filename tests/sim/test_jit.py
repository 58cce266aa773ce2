"""The compiled engine's numba pipeline (reformation.sim._jit): numba's own, less four passes, its
SSA reconstruction and two of its three branch prunings."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from numba.core import errors, typed_passes, untyped_passes

from reformation.sim._jit import ONCE, SSA, UNNEEDED, LeanPipeline


def _passes_run(dispatcher) -> list[str]:
    times = dispatcher.overloads[dispatcher.signatures[0]].metadata["pipeline_times"]
    return [key.split("_", 1)[1] for stage in times.values() for key in stage]


def test_the_lean_pipeline_runs_numbas_passes_less_the_six_and_prunes_once():
    """Every name in UNNEEDED, SSA and ONCE is a pass of this numba (a rename would leave it
    in, silently slower), and a function compiled with LeanPipeline runs every pass of numba's
    default pipeline except those, branch pruning once where numba runs it three times, with
    the same result."""
    classes = {getattr(untyped_passes, name, None) or getattr(typed_passes, name) for name in UNNEEDED | SSA}
    assert len(classes) == 6
    prune = getattr(untyped_passes, ONCE)

    def total(a):
        s = 0.0
        for x in a:
            s += x
        return s

    lean, full = njit(pipeline_class=LeanPipeline)(total), njit(total)
    a = np.arange(4.0)
    assert lean(a) == full(a) == 6.0
    lean_passes, full_passes = _passes_run(lean), _passes_run(full)
    assert full_passes.count(prune._name) == 3
    left_out = {c._name for c in classes}
    first = full_passes.index(prune._name)
    expected = [p for at, p in enumerate(full_passes) if p not in left_out and (p != prune._name or at == first)]
    assert lean_passes == expected


def test_without_ssa_a_name_has_one_type():
    """Without numba's SSA pass a name assigned an integer index in one loop and a float in
    another does not compile (numba's own pipeline types each assignment apart), the reason
    the kernels give every name one type; names of one type compile to the same numbers, the
    counter's literal start included."""

    def reused(a):
        s = 0.0
        for j in range(2):
            i = j
            s += a[i]
        for j in range(2):
            i = 0.5 * j
            s += i
        return s

    def counted(a):
        q = 0
        s = 0.0
        for x in a:
            q += 1
            s += x * q
        return q, s

    a = np.arange(4.0)
    assert njit(reused)(a) == 1.5
    with pytest.raises(errors.TypingError):
        njit(pipeline_class=LeanPipeline)(reused)(a)
    assert njit(pipeline_class=LeanPipeline)(counted)(a) == njit(counted)(a) == (4, 20.0)


def test_the_lean_pipeline_prunes_a_branch_on_an_argument_that_is_none():
    """A branch on ``x is None`` with ``x`` None is gone before typing (the scalar kernel's
    plain variant relies on it): the dead branch reads an attribute None does not have, and
    would not type."""

    def draw(gen, x):
        if gen is None:
            return x
        return x + gen.random()

    lean = njit(pipeline_class=LeanPipeline)(draw)
    assert lean(None, 2.0) == 2.0
    assert lean(np.random.default_rng(0), 2.0) == 2.0 + np.random.default_rng(0).random()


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
