"""What a run is judged by: online metrics over the batch (:mod:`reformation.metrics.accumulate`)."""

from reformation.metrics.accumulate import MetricsAccumulator

__all__ = ["MetricsAccumulator"]
