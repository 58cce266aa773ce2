"""The default metrics, registered in this order (the update order, and the order of the keys
of a per-episode dict). Later observers may read earlier ones (``requires``)."""

from __future__ import annotations

from reformation.metrics.admission import ExtraLinks
from reformation.metrics.base import register_metric
from reformation.metrics.communication import CommunicationLoss
from reformation.metrics.deadlock import Deadlock
from reformation.metrics.effort import Effort
from reformation.metrics.formation_error import FormationError, Settling
from reformation.metrics.formations import Formations
from reformation.metrics.infeasible import InfeasibleSteps
from reformation.metrics.links import LinkEvents
from reformation.metrics.proximity import Proximity
from reformation.metrics.recovery import Recovery
from reformation.metrics.walls import WallProximity

__all__ = ["DEFAULT_METRICS"]

DEFAULT_METRICS = (Proximity, Effort, Settling, FormationError, LinkEvents, ExtraLinks, CommunicationLoss,
                   InfeasibleSteps, Recovery, WallProximity, Deadlock, Formations)

for _cls in DEFAULT_METRICS:
    register_metric(_cls)
