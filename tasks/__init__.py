"""Prefect tasks: each is one call into the core (compute: :mod:`tipforge.app.designing`,
:mod:`tipforge.app.evaluation`) or :mod:`tipforge.app.store` and :mod:`tipforge.app.runs`
(persistence). Compute tasks return tables and are cached on the content of their inputs and
the code (:mod:`tasks.caching`); persistence tasks write them into the run and retry, since only
I/O can fail transiently."""
