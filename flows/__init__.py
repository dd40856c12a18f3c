"""Prefect flows of the pipeline: ``design``, ``evaluate`` and ``pipeline`` (design → evaluate →
report). Flows only wire tasks (:mod:`tasks`) together; the work is in :mod:`tipforge`."""
