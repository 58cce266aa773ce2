"""The security claim, measured: what intruders do to the formation.

An intruder is an agent outside A that broadcasts a forged formation reference from
within range of the formation. Under the paper's whitelist rule (eq. 11) no agent admits
it, so every command is bit-identical to the run without it. Under ``trust = "open"``
(admit any sender within R_c) it enters A'(k) and pulls the formation.
:func:`intruder_effect` lives with the other analyses of a run, in :mod:`reformation.sim.analysis`.
"""

from reformation.sim.analysis import intruder_effect

__all__ = ["intruder_effect"]
