"""A small "user project" that extends reformation from outside the package.

Three plug-ins, each a plain module that imports only reformation's public API:

* :mod:`user_plugins.keep_out`: an avoidance law, ``keep_out``;
* :mod:`user_plugins.peak_speed`: a metric, ``peak_speed``;
* :mod:`user_plugins.saturated_integrator`: a dynamics model, ``saturated_integrator``.

None of the modules registers anything when imported: ``pytest --doctest-modules``
imports every module under ``tests/``, and a registration at import would leak into every
other test. The tests register them in fixtures that unregister them afterwards
(``tests/test_extending.py``); a real project registers them once, at start-up.
docs/extending.md walks through the three.
"""
