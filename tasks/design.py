"""Tasks of the design stage: contact areas per training object, difference blocks, one
clustering per K, the primitives, one SQP design per primitive (:mod:`tipforge.app.designing`),
each from tables (values) to tables; the stage's tables are written once it ends
(:mod:`tasks.persist`)."""

from __future__ import annotations

from typing import Any

import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.caching import COMPUTE
from tipforge.app import designing
from tipforge.catalog import CatalogObject, load_catalog
from tipforge.clustering import Clustering


@task(name="training-objects", cache_policy=NO_CACHE)
def training_objects(training: str, params: designing.DesignParams) -> list[CatalogObject]:
    """The training catalog's objects with example grasps, checked against the parameters."""
    catalog = designing.check_training(load_catalog(training), params)
    return designing.training_objects(catalog)


@task(name="contact-areas", task_run_name="contact-areas-{obj.name}", **COMPUTE)
def contact_areas(obj: CatalogObject, params: designing.DesignParams) -> pa.Table:
    """Sample the object and extract the contact area of every finger of its example grasps."""
    return designing.object_area_table(obj, params)


@task(name="merge-areas", cache_policy=NO_CACHE)
def merge_areas(tables: list[pa.Table]) -> pa.Table:
    """The per-object contact areas as one ``contact_areas`` table, ids 0..N-1."""
    return designing.merge_area_tables(tables)


@task(name="difference-block", task_run_name="differences-rows-{start}-{stop}", **COMPUTE)
def difference_block(areas: pa.Table, start: int, stop: int) -> pa.Table:
    """γ of the area pairs (i, j > i) with i in [start, stop)."""
    return designing.difference_block(areas, start, stop)


@task(name="merge-differences", cache_policy=NO_CACHE)
def merge_differences(blocks: list[pa.Table], n: int) -> pa.Table:
    """The difference blocks as the ``differences`` table."""
    return designing.merge_difference_blocks(blocks, n)


@task(name="cluster", task_run_name="cluster-k{k}", **COMPUTE)
def cluster(differences: pa.Table, n: int, k: int, params: designing.DesignParams
            ) -> Clustering:
    """The optimal (or budgeted) clustering into K contact primitives."""
    return designing.cluster_for_k(differences, n, k, params)


@task(name="primitives", **COMPUTE)
def primitives(areas: pa.Table, differences: pa.Table, clusterings: list[Clustering],
               params: designing.DesignParams) -> dict[str, pa.Table]:
    """The elbow of W(K) and the chosen assignment (``elbow`` and ``primitives`` tables)."""
    return designing.primitive_tables(areas, differences, clusterings, params)


@task(name="design-fingertip", task_run_name="design-fingertip-{primitive}", **COMPUTE)
def design_fingertip(areas: pa.Table, primitives: pa.Table, primitive: int,
                     params: designing.DesignParams) -> dict[str, list[dict[str, Any]]]:
    """SQP of one primitive's Bézier fingertip."""
    return designing.design_primitive(areas, primitives, primitive, params)


@task(name="flat-fingertip", **COMPUTE)
def flat_fingertip(params: designing.DesignParams) -> dict[str, list[dict[str, Any]]]:
    """The flat baseline fingertip."""
    return designing.flat_fingertip(params)


@task(name="merge-fingertips", cache_policy=NO_CACHE)
def merge_fingertips(parts: list[dict[str, list[dict[str, Any]]]]) -> dict[str, pa.Table]:
    """The designs as the ``fingertips`` and ``design_residuals`` tables."""
    return designing.merge_rows(parts)
