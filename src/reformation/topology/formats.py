"""Graph files (edge lists, adjacency lists, GraphML, GML, 0/1 matrices) and networkx graphs:
the readers live in :mod:`reformation.config.graphs`, below the scenario schema, so that a
scenario's ``formation.graph`` can name a graph file; this module keeps the topology-side
name."""

from reformation.config.graphs import *  # noqa: F401,F403
from reformation.config.graphs import __all__, _check_format  # noqa: F401
