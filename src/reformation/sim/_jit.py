"""numba's nopython pipeline without the passes the compiled engine's kernels do not need.

The kernels (:mod:`reformation.sim._kernel`, :mod:`reformation.sim._lanes`) are loops over
arrays and scalars: no closures, comprehensions or array expressions. Four of numba's passes
look for those and find nothing, yet they walk the whole function, and numba prunes branches
on constants three times where once does it. Without them a fresh process's first run with an
empty cache took 15.5-15.6 s instead of 17.8-19.5 s (one episode: the scalar kernel) and
20.5-20.9 s instead of 22.7-24.1 s (100 episodes: the lane kernel), old and new alternated
(``docs/performance.md``). The kernels run as fast, and ``tests/sim`` holds them to the NumPy
engine and to each other to the bit.

The one pruning kept (numba's first, before inlining) is what lets the scalar kernel compile
without the code a run does not use: its branches on ``gen is None`` are decided there
(:func:`reformation.sim._kernel.run_episodes`). A pass this module does not find by name
(another numba) is simply not removed.

numba's SSA reconstruction is left out too (``ReconstructSSA``, and the stripping of its phi
nodes before lowering: :data:`SSA`), the largest of numba's own passes over the lane kernel
(2.4 s of its compile, 0.7 s more for the phis). Without it numba gives a name one type across
the blocks of a function (within a block it still types each assignment apart), so the kernels
give every name one type: a name that is an index in one loop and a weight in another becomes
a float in both, which does not compile where it indexes (``tests/sim/test_jit.py``). Compiled
both ways, the kernels' type maps differ only where SSA typed a name's start as a literal
(``q = 0`` before ``q += 1``): the same integers and booleans. LLVM builds its own
SSA form from numba's stack slots, so the machine code runs as fast; a fresh process's first
100 episodes took 15.3 s and 15.4 s instead of 20.6 s and 19.4 s, its first episode 9.5 s and
9.4 s instead of 11.1 s and 11.4 s, alternated (``docs/performance.md``).
"""

from __future__ import annotations

from numba.core.compiler import CompilerBase, DefaultPassBuilder

#: The passes left out: closures and comprehensions inlined (``InlineClosureLikes``), the
#: rewrites before and after type inference (``RewriteSemanticConstants``, ``GenericRewrites``,
#: ``NopythonRewrites``: constant folding of ``len`` of tuples, static ``getitem`` of constant
#: indices into tuples, array expressions).
UNNEEDED = frozenset({"InlineClosureLikes", "RewriteSemanticConstants", "GenericRewrites", "NopythonRewrites"})
#: Run once, where numba first runs it, not three times.
ONCE = "DeadBranchPrune"
#: numba's SSA form and its undoing before lowering, left out (the kernels give a name one type).
SSA = frozenset({"ReconstructSSA", "PreLowerStripPhis"})


class LeanPipeline(CompilerBase):
    """numba's nopython pipeline less the passes in :data:`UNNEEDED` and :data:`SSA` and the
    repeats of :data:`ONCE` (``@njit(..., pipeline_class=LeanPipeline)``; cached on disk as any
    other)."""

    def define_pipelines(self):
        pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
        kept, seen = [], set()
        for p, what in pm.passes:
            name = p.__name__
            if name in UNNEEDED or name in SSA or (name == ONCE and name in seen):
                continue
            seen.add(name)
            kept.append((p, what))
        pm.passes = kept
        pm.finalize()
        return [pm]
