"""tipforge's application layer: the pipeline's stages as functions from values to tables
(:mod:`~tipforge.app.designing`, :mod:`~tipforge.app.evaluation`,
:mod:`~tipforge.app.recommending`), the tables' schemas and store, the run directory's manifest
and its read model (:mod:`~tipforge.app.runview`), and the run configuration.

It sits above the numerical core (the modules of :mod:`tipforge` itself), which imports
nothing from here and does no I/O of runs; the flows, tasks, report and command line sit above
both (``tests/test_architecture.py``).
"""
