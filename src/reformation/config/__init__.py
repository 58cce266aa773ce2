"""Configuration: the scenario schema and its rules (:mod:`~reformation.config.scenario`), field
validation with one-line errors (:mod:`~reformation.config.validation`), the registries of laws
and dynamics with lazy entry points (:mod:`~reformation.config.registry`), the scenario reference
generated from the fields' metadata (:mod:`~reformation.config.schema`, ``docs/scenario.md``), and the
built-in scenario files. Imports no algorithm: graph checks and step bounds run when the model is built."""
