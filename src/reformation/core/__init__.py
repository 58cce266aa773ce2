"""The model's building blocks, arrays with a leading batch axis: geometry, pair searches
(:mod:`~reformation.core.spatial`), obstacle tracks, the consensus law (eq. 2,
:mod:`~reformation.core.formation`), links (eq. 11, :mod:`~reformation.core.links`),
communication faults, sensing (eq. 3, :mod:`~reformation.core.sensing`), the dense/tree size
policy (:mod:`~reformation.core.sizes`) and whole-or-nothing file writes."""
