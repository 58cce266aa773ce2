"""Studies built on the simulator: batched Monte Carlo (:mod:`~reformation.studies.episodes`),
suites of scenarios and the law comparison (:mod:`~reformation.studies.suites`,
:mod:`~reformation.studies.compare`), the Theorem 1 audit, large swarms and the security
claim."""
