"""The design stage (Sections III-IV): training catalog → contact areas → difference matrix →
contact primitives (one clustering per K, the elbow) → one fingertip per primitive, each step a
function from tables (values) to tables, so a Prefect task is one call and nothing here reads
or writes a file (the run's tables and printable solids are written above, by the flows)."""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import pyarrow as pa

from tipforge.app import store
from tipforge.catalog import Catalog, CatalogObject
from tipforge.checks import check_seed
from tipforge.clustering import METHODS as CLUSTERING_METHODS
from tipforge.clustering import Clustering, ClusteringError, cluster, elbow_of
from tipforge.contact import TipShape, difference_pairs
from tipforge.defaults import BASIN_HOPS, DEFAULT_SEED, K_MAX, MAX_BASIN_HOPS, SAMPLING_DENSITY
from tipforge.errors import TipforgeError
from tipforge.fingertip import Design, design, flat, least_squares
from tipforge.training import object_areas


class DesignError(TipforgeError):
    """Bad parameters of the design stage."""


@dataclass(frozen=True)
class DesignParams:
    """Parameters of the design stage (recorded in the manifest); defaults in ``defaults``."""

    tip: TipShape = field(default_factory=TipShape)
    density: float = SAMPLING_DENSITY
    seed: int = DEFAULT_SEED
    #: Largest K on the elbow curve (``defaults.K_MAX``, why there).
    k_max: int = K_MAX
    #: Clustering method for every K ("exact" proves optimality; "heuristic" for large N).
    clustering: str = "exact"
    #: Fix K instead of taking the knee (None: the elbow decides).
    k: int | None = None
    #: Basin hops of each fingertip's design (``defaults.BASIN_HOPS``, why there).
    hops: int = BASIN_HOPS

    def upstream(self) -> DesignParams:
        """These parameters with K and the hops at their defaults: what the contact areas and
        the clusterings depend on (K picks among the clusterings, hops shape the designs), so
        a K sweep computes them once."""
        return replace(self, k=None, hops=BASIN_HOPS)

    def __post_init__(self) -> None:
        if not isinstance(self.tip, TipShape):
            raise DesignError(f"design: expected tip to be a TipShape, got {self.tip!r}")
        if isinstance(self.density, bool) or not (isinstance(self.density, int | float)
                                                   and np.isfinite(self.density)
                                                   and self.density > 0):
            raise DesignError(f"design: expected density > 0 samples per m², got "
                              f"{self.density!r}")
        check_seed(self.seed, "the design seed")
        if isinstance(self.k_max, bool) or not isinstance(self.k_max, int) or self.k_max < 1:
            raise DesignError(f"design: expected k_max ≥ 1, got {self.k_max!r}")
        if self.k is not None and (isinstance(self.k, bool) or not isinstance(self.k, int)
                                   or self.k < 1):
            raise DesignError(f"design: expected the number of primitives k ≥ 1, got "
                              f"{self.k!r}")
        if isinstance(self.hops, bool) or not isinstance(self.hops, int) or self.hops < 0:
            raise DesignError(f"design: expected hops to be a count ≥ 0, got {self.hops!r}")
        if self.hops > MAX_BASIN_HOPS:
            raise DesignError(f"design: expected hops to be a count ≤ {MAX_BASIN_HOPS} "
                              f"(defaults.MAX_BASIN_HOPS), got {self.hops!r}")
        if self.clustering not in CLUSTERING_METHODS:
            raise DesignError(f"design: expected clustering in "
                              f"{', '.join(CLUSTERING_METHODS)}, got {self.clustering!r}")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def contact_count(catalog: Catalog) -> int:
    """The number of contact areas a training catalog's example grasps give."""
    return sum(len(g.contacts) for o in catalog.objects for g in o.grasps)


def check_training(catalog: Catalog, params: DesignParams) -> Catalog:
    """A training catalog the design stage can use with ``params``: it has example grasps, and
    a fixed K is at most the number of its contact areas (checked before any work starts)."""
    n = contact_count(catalog)
    if n == 0:
        raise DesignError(f"training catalog {str(catalog.path)!r} has no object with example "
                          f"grasps")
    if params.k is not None and params.k > n:
        raise DesignError(f"design: expected the number of primitives k ≤ {n} (the contact areas "
                          f"of {str(catalog.path)!r}), got {params.k}")
    return catalog


def object_area_table(obj: CatalogObject, params: DesignParams) -> pa.Table:
    """The contact areas of one training object's example grasps (eq. 1-2) as a
    ``contact_areas`` table, ids from 0 (:func:`merge_area_tables` numbers the catalog)."""
    return store.areas_table(object_areas(obj, params.tip, 0, params.density, params.seed))


def merge_area_tables(tables: list[pa.Table]) -> pa.Table:
    """Per-object area tables, in catalog order, as one table with ids 0..N-1."""
    if not tables:
        raise TipforgeError("the training catalog has no example grasps: no contact areas to "
                            "cluster")
    merged = pa.concat_tables(tables)
    ids = pa.array(np.arange(merged.num_rows), pa.int32())
    return store.check_table("contact_areas", merged.set_column(0, "area_id", ids))


#: Pairs of contact areas per difference task: at about 10 µs a pair (bench/difference.py) a
#: block is a few tenths of a second, long enough that scheduling it costs little, and N = 200
#: areas (19 900 pairs) is one block.
DIFFERENCE_BLOCK_PAIRS = 20_000


def difference_blocks(n: int, pairs_per_block: int = DIFFERENCE_BLOCK_PAIRS
                      ) -> list[tuple[int, int]]:
    """Row ranges [start, stop) of the upper triangle of an N × N difference matrix holding
    about ``pairs_per_block`` pairs each (row i holds the N - 1 - i pairs (i, j > i))."""
    if n < 2:
        return [(0, n)]
    per_row = np.arange(n - 1, -1, -1)
    total = int(per_row.sum())
    blocks = max(1, -(-total // pairs_per_block))
    bounds = np.searchsorted(np.cumsum(per_row), np.linspace(0, total, blocks + 1)[1:-1])
    edges = [0, *sorted({int(b) + 1 for b in bounds}), n]
    return [(a, b) for a, b in itertools.pairwise(edges) if b > a]


def difference_block(areas_table: pa.Table, start: int, stop: int) -> pa.Table:
    """γ (eq. 3) of every pair (i, j > i) of a ``contact_areas`` table with i in
    [start, stop), as (i, j, gamma) rows."""
    areas = store.areas_from_table(areas_table)
    n = len(areas)
    i, j = np.triu_indices(n, k=1)
    keep = (i >= start) & (i < stop)
    pairs = np.stack([i[keep], j[keep]], axis=1)
    g = difference_pairs([a.area for a in areas], pairs)
    return pa.table({"i": pa.array(pairs[:, 0], pa.int32()), "j": pa.array(pairs[:, 1], pa.int32()),
                     "gamma": pa.array(g, pa.float64())})


def merge_difference_blocks(blocks: list[pa.Table], n: int) -> pa.Table:
    """Upper-triangle blocks as the full ``differences`` table (every ordered pair i != j)."""
    gamma = np.zeros((n, n), dtype=np.float64)
    for b in blocks:
        i, j = b.column("i").to_numpy(), b.column("j").to_numpy()
        gamma[i, j] = gamma[j, i] = b.column("gamma").to_numpy()
    return store.differences_table(gamma)


def k_range(n: int, params: DesignParams) -> list[int]:
    """The K of the elbow curve: 1..min(k_max, N), extended to a fixed ``params.k``."""
    if params.k is not None and not 1 <= params.k <= n:
        raise ClusteringError(f"Expected the fixed number of primitives k in [1, {n}] (the "
                              f"number of contact areas), got {params.k}")
    return list(range(1, min(max(params.k_max, params.k or 0), n) + 1))


def cluster_for_k(differences: pa.Table, n: int, k: int, params: DesignParams) -> Clustering:
    """The clustering of N areas into K primitives (Section III-B) from their ``differences``
    table."""
    return cluster(store.gamma_from_table(differences, n), k, method=params.clustering,
                   rng=params.seed)


def primitive_tables(areas_table: pa.Table, differences: pa.Table,
                     clusterings: list[Clustering], params: DesignParams) -> dict[str, pa.Table]:
    """The elbow of W(K) over the clusterings and the chosen assignment → the ``elbow`` and
    ``primitives`` tables."""
    ids = areas_table.column("area_id").to_pylist()
    result = elbow_of(store.gamma_from_table(differences, len(ids)), clusterings)
    if params.k is not None:
        result = type(result)(ks=result.ks, w=result.w, clusterings=result.clusterings,
                              chosen=params.k)
    return {"elbow": store.elbow_table(result),
            "primitives": store.primitives_table(ids, result.best.labels, result.chosen)}


def primitives(primitives_table: pa.Table) -> list[int]:
    """The primitives of an assignment (a ``primitives`` table), in order."""
    return sorted(set(primitives_table.column("primitive").to_pylist()))


def design_primitive(areas_table: pa.Table, primitives_table: pa.Table, primitive: int,
                     params: DesignParams) -> dict[str, list[dict[str, Any]]]:
    """The SQP fingertip of one primitive (eq. 8-10) and its residuals beside those of the
    bounded least-squares fit and the flat tip on the same member areas → ``fingertips`` and
    ``design_residuals`` rows."""
    areas = store.areas_from_table(areas_table)
    prim = primitives_table.column("primitive").to_pylist()
    members = [a for a, p in zip(areas, prim, strict=True) if p == primitive]
    if not members:
        raise TipforgeError(f"primitive {primitive} has no member contact areas")
    name = store.fingertip_name(primitive)
    points = [a.area.points for a in members]
    d = design(points, params.tip, hops=params.hops)
    fit_res = least_squares(params.tip, points).residuals
    flat_res = flat(params.tip, points).residuals
    residual_rows = []
    for a, g, gl, gf in zip(members, d.residuals, fit_res, flat_res, strict=True):
        for tip, surface, value in ((name, "designed", g), (name, "least-squares", gl),
                                    ("flat", "flat", gf)):
            residual_rows.append({"area_id": a.area_id, "fingertip": tip, "surface": surface,
                                  "primitive": primitive, "gamma": float(value),
                                  "rms_mm": float(np.sqrt(value) * 1e3)})
    return {"fingertips": [store.fingertip_row(name, primitive, d, len(members))],
            "design_residuals": residual_rows}


def flat_fingertip(params: DesignParams) -> dict[str, list[dict[str, Any]]]:
    """The flat baseline fingertip's ``fingertips`` row."""
    return {"fingertips": [store.fingertip_row("flat", None, flat(params.tip), 0)],
            "design_residuals": []}


def merge_rows(parts: list[dict[str, list[dict[str, Any]]]]) -> dict[str, pa.Table]:
    """Row lists of several steps, concatenated per table, as tables of their schemas."""
    names = sorted({name for part in parts for name in part})
    return {name: store.rows_table(name, [r for part in parts for r in part.get(name, [])])
            for name in names}


def fingertip_design(fingertips: pa.Table, name: str, source: str = "the fingertips table"
                     ) -> Design:
    """The design of fingertip ``name`` in a ``fingertips`` table (``source`` names the table
    in the error where it has none of that name)."""
    rows = fingertips.to_pylist()
    for row in rows:
        if row["fingertip"] == name:
            return store.design_from_row(row)
    raise TipforgeError(f"no fingertip {name!r} in {source!r} (it has "
                        f"{', '.join(r['fingertip'] for r in rows)})")


def training_objects(catalog: Catalog) -> list[CatalogObject]:
    """The training objects that have example grasps, in catalog order."""
    objects = [o for o in catalog.objects if o.grasps]
    if not objects:
        raise TipforgeError(f"training catalog {str(catalog.path)!r} has no object with example "
                            f"grasps")
    return objects
