"""What a run is judged by: online metrics over the batch, as observers in a registry.

* :mod:`reformation.metrics.base`: :class:`MetricContext` (fixed things of a run),
  :class:`MetricFrame` (one step), :class:`Metric` (the observer interface), the registry
  (:func:`register_metric`, :func:`unregister_metric`, :func:`metric_names`), the collection
  :class:`Metrics` and its result :class:`EpisodeTable` (flat per-episode ``rows``, per-agent
  and per-link ``arrays``, :meth:`EpisodeTable.to_dicts` for ``metrics.json``);
* the default observers, in update order (:data:`DEFAULT_METRICS`): ``proximity``
  (clearance, contacts, protection time), ``effort``, ``settling``, ``formation_error``,
  ``link_events``, ``admission``, ``communication``, ``infeasible``, ``recovery``, ``walls``
  (wall clearance and contacts), ``deadlock``;
* :class:`MetricsAccumulator` (:mod:`reformation.metrics.accumulate`): the previous
  interface (keyword constructor, ``update(t, positions, ...)``, ``finalize(t_end,
  link_pairs) -> list[dict]``) on top of :class:`Metrics`.

Memory does not grow with run length.

Results: ``Metrics(context).finalize()`` is an :class:`EpisodeTable`; ``table.rows`` is a dict
of ``(B,)`` NumPy columns (``pandas.DataFrame(table.rows)`` in one call; pandas is not a
dependency), ``table.arrays`` the ``(B, N)`` per-agent and ``(B, L)`` per-link arrays, and
``table.to_dicts(link_pairs)`` the per-episode dicts of ``metrics.json``. A ``None`` there
(no obstacle, never settled, never recovered) is NaN in the table, in the columns listed
in ``table.nullable`` only.
"""

from reformation.metrics.base import (BOOKKEEPING, EpisodeTable, Metric, MetricContext, MetricFrame, Metrics,
                                      metric_class, metric_names, register_metric, registered_metrics,
                                      unregister_metric)
from reformation.metrics.defaults import DEFAULT_METRICS
from reformation.metrics.accumulate import MetricsAccumulator

__all__ = ["MetricsAccumulator", "Metrics", "MetricContext", "MetricFrame", "Metric", "EpisodeTable",
           "BOOKKEEPING", "DEFAULT_METRICS", "register_metric", "unregister_metric", "metric_names",
           "metric_class", "registered_metrics"]
