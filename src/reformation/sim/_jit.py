"""numba's nopython pipeline without the passes the compiled engine's kernels do not need.

The kernels (:mod:`reformation.sim._kernel`, :mod:`reformation.sim._lanes`) are loops over
arrays and scalars: no closures, comprehensions or array expressions, no branch on a
constant. Five of numba's passes look for those and find nothing, yet they walk the whole
function (dead-branch pruning three times). Without them a fresh process's first run with an empty
cache took 15.5-15.6 s instead of 17.8-19.5 s (one episode: the scalar kernel) and 20.5-20.9 s
instead of 22.7-24.1 s (100 episodes: the lane kernel), old and new alternated
(``docs/performance.md``). The kernels run as fast, and ``tests/sim`` holds them to the NumPy
engine and to each other to the bit. A pass this module does not find by name (another
numba) is simply not removed; ``ReconstructSSA`` stays (without it numba types a name once
for the whole function, and the kernels reuse names for an index and a weight).
"""

from __future__ import annotations

from numba.core.compiler import CompilerBase, DefaultPassBuilder

#: The passes left out: closures and comprehensions inlined (``InlineClosureLikes``), the
#: rewrites before and after type inference (``RewriteSemanticConstants``, ``GenericRewrites``,
#: ``NopythonRewrites``: constant folding of ``len`` of tuples, static ``getitem`` of constant
#: indices into tuples, array expressions), and branches on constants pruned
#: (``DeadBranchPrune``, three times).
UNNEEDED = frozenset({"InlineClosureLikes", "RewriteSemanticConstants", "DeadBranchPrune", "GenericRewrites",
                      "NopythonRewrites"})


class LeanPipeline(CompilerBase):
    """numba's nopython pipeline less the passes in :data:`UNNEEDED` (``@njit(...,
    pipeline_class=LeanPipeline)``; cached on disk as any other)."""

    def define_pipelines(self):
        pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
        pm.passes = [(p, what) for p, what in pm.passes if p.__name__ not in UNNEEDED]
        pm.finalize()
        return [pm]
