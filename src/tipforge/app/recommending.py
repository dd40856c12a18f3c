"""The recommendation stage on a run's tables: which pairs to mount and which designs to print
for the objects of a catalog (:mod:`tipforge.coverage`, :mod:`tipforge.recommendation`), as the
run's ``coverage`` and ``recommendation`` tables."""

from __future__ import annotations

from typing import Any

import pandas as pd

from tipforge import coverage, recommendation
from tipforge.app import store


def recommendation_tables(objects: Any, plans: pd.DataFrame, stability: pd.DataFrame,
                          rule: Any, mounts: int, prints: int | None, where: str
                          ) -> dict[str, Any]:
    """The ``coverage`` and ``recommendation`` tables (pyarrow) for the catalog ``objects``
    from a run's ``plans`` and ``stability`` frames under the load ``rule``
    (:class:`tipforge.coverage.LoadRule`); ``where`` names the run in errors."""
    coverage.check_evaluated(objects, plans, where)
    frame = coverage.coverage(plans[plans.object.isin([o.name for o in objects])], stability,
                              coverage.catalog_loads(objects, rule))
    rec = recommendation.recommend(frame, mounts, prints, rule.describe())
    return {"coverage": store.rows_table("coverage", coverage.coverage_rows(frame)),
            "recommendation": store.rows_table("recommendation",
                                               recommendation.recommendation_rows(rec))}
