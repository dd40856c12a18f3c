"""Tasks of the design flow: contact areas per training object, difference blocks, one
clustering per K, one SQP design per primitive."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
from prefect import task

from tasks.caching import COMPUTE
from tipforge import stages
from tipforge.catalog import CatalogObject
from tipforge.clustering import Clustering


@task(name="contact-areas", task_run_name="contact-areas-{obj.name}", **COMPUTE)
def contact_areas(obj: CatalogObject, params: stages.DesignParams) -> pa.Table:
    """Sample the object and extract the contact area of every finger of its example grasps."""
    return stages.object_area_table(obj, params)


@task(name="difference-block", task_run_name="differences-rows-{start}-{stop}", **COMPUTE)
def difference_block(areas_path: Path, start: int, stop: int) -> pa.Table:
    """γ of the area pairs (i, j > i) with i in [start, stop)."""
    return stages.difference_block(areas_path, start, stop)


@task(name="cluster", task_run_name="cluster-k{k}", **COMPUTE)
def cluster(differences_path: Path, n: int, k: int, params: stages.DesignParams) -> Clustering:
    """The optimal (or budgeted) clustering into K contact primitives."""
    return stages.cluster_for_k(differences_path, n, k, params)


@task(name="primitives", **COMPUTE)
def primitives(areas_path: Path, differences_path: Path, clusterings: list[Clustering],
               params: stages.DesignParams) -> dict[str, pa.Table]:
    """The elbow of W(K) and the chosen assignment."""
    return stages.primitive_tables(areas_path, differences_path, clusterings, params)


@task(name="design-fingertip", task_run_name="design-fingertip-{primitive}", **COMPUTE)
def design_fingertip(areas_path: Path, primitives_path: Path, primitive: int,
                     params: stages.DesignParams) -> dict[str, list[dict[str, Any]]]:
    """SQP of one primitive's Bézier fingertip."""
    return stages.design_primitive(areas_path, primitives_path, primitive, params)


@task(name="flat-fingertip", **COMPUTE)
def flat_fingertip(params: stages.DesignParams) -> dict[str, list[dict[str, Any]]]:
    """The flat baseline fingertip."""
    return stages.flat_fingertip(params)
