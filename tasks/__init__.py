"""Prefect tasks: each is one call into :mod:`tipforge.stages` (compute) or :mod:`tipforge.store`
(persistence). Compute tasks return tables and are cached on the content of their inputs and
the code (:mod:`tasks.caching`); persistence tasks write them into the run and retry, since only
I/O can fail transiently."""
