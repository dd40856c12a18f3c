"""Prefect tasks: each is one call into the application layer (compute: the stages of
:mod:`tipforge.app.designing`, :mod:`tipforge.app.evaluation` and
:mod:`tipforge.app.physics_check`, values in and tables out) or into its persistence
(:mod:`tipforge.app.store`, :mod:`tipforge.app.runs`). The compute tasks that cost are cached on
the content of their inputs and the code they reach (:mod:`tasks.caching`), the quick merges of
their results are not; persistence tasks write results into the run and retry, since only I/O
can fail transiently.
"""
