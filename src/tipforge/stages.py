"""The pipeline's stages as plain functions: one step of work plus its persistence.

Each stage reads its inputs from the run directory (or the catalog), calls the core, and writes
one table. The command line runs them in order without Prefect; the Prefect tasks wrap the same
functions, so the work and its storage are defined once.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np
import pyarrow as pa

from tipforge import store
from tipforge.catalog import Catalog, CatalogObject
from tipforge.clustering import ClusteringError, elbow
from tipforge.contact import TipShape, difference_matrix
from tipforge.defaults import DEFAULT_SEED, SAMPLING_DENSITY
from tipforge.errors import TipforgeError
from tipforge.fingertip import Design, design, export_3mf, export_stl, flat, solid
from tipforge.planner import PlannerParams, plan
from tipforge.shapes import build_mesh
from tipforge.stability import PAPER_DIRECTIONS, StabilityParams, pull_test, robustness
from tipforge.training import catalog_areas, object_seed


@dataclass(frozen=True)
class DesignParams:
    """Parameters of the design stage (recorded in the manifest); defaults in ``defaults``."""

    tip: TipShape = field(default_factory=TipShape)
    density: float = SAMPLING_DENSITY
    seed: int = DEFAULT_SEED
    #: Largest K on the elbow curve; the paper found K = 3 or 4, 8 leaves room past the knee.
    k_max: int = 8
    #: Clustering method for every K ("exact" proves optimality; "heuristic" for large N).
    clustering: str = "exact"
    #: Fix K instead of taking the knee (None: the elbow decides).
    k: int | None = None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def new_run_dir(root: str | Path, prefix: str = "run") -> Path:
    """A fresh ``root/<prefix>-<UTC timestamp>`` directory (suffixed if it exists)."""
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{prefix}-{stamp}"
    path, k = base, 1
    while path.exists():
        path = base.with_name(f"{base.name}-{k}")
        k += 1
    path.mkdir(parents=True)
    return path


def extract_training_areas(catalog: Catalog, run_dir: Path, params: DesignParams,
                           progress: Callable[[str], None] | None = None) -> Path:
    """Training contact areas of every example grasp → ``contact_areas.parquet``."""
    areas = catalog_areas(catalog, params.tip, params.density, params.seed, progress)
    return store.write_table(run_dir, "contact_areas", store.areas_table(areas))


def compute_differences(run_dir: Path) -> Path:
    """The difference matrix of the stored contact areas → ``differences.parquet``."""
    areas = store.areas_from_table(store.read_table(run_dir, "contact_areas"))
    gamma = difference_matrix([a.area for a in areas])
    return store.write_table(run_dir, "differences", store.differences_table(gamma))


def cluster_primitives(run_dir: Path, params: DesignParams) -> Path:
    """Elbow curve and chosen assignment from the stored differences → ``elbow.parquet``,
    ``primitives.parquet``."""
    areas = store.read_table(run_dir, "contact_areas")
    n = areas.num_rows
    gamma = store.gamma_from_table(store.read_table(run_dir, "differences"), n)
    if params.k is not None and not 1 <= params.k <= n:
        raise ClusteringError(f"Expected the fixed number of primitives k in [1, {n}] (the "
                              f"number of contact areas), got {params.k}")
    k_max = min(max(params.k_max, params.k or 0), n)
    result = elbow(gamma, k_max, method=params.clustering, rng=params.seed)
    if params.k is not None:
        result = type(result)(ks=result.ks, w=result.w, clusterings=result.clusterings,
                              chosen=params.k)
    store.write_table(run_dir, "elbow", store.elbow_table(result))
    ids = areas.column("area_id").to_pylist()
    return store.write_table(run_dir, "primitives",
                             store.primitives_table(ids, result.best.labels, result.chosen))


ROMAN = ("I", "II", "III", "IV", "V", "VI", "VII", "VIII", "IX", "X", "XI", "XII")


def fingertip_name(primitive: int) -> str:
    """The paper's fingertip names: I, II, III, ... by primitive (then F13, F14, ...)."""
    return ROMAN[primitive] if primitive < len(ROMAN) else f"F{primitive + 1}"


def design_fingertips(run_dir: Path, params: DesignParams) -> Path:
    """One SQP design per primitive plus the flat baseline → ``fingertips.parquet``,
    ``design_residuals.parquet`` and printable ``fingertips/<name>.stl`` / ``.3mf``."""
    areas = store.areas_from_table(store.read_table(run_dir, "contact_areas"))
    prim = store.read_table(run_dir, "primitives").column("primitive").to_pylist()
    rows, residual_rows = [], []
    base = flat(params.tip)
    for c in sorted(set(prim)):
        members = [a for a, p in zip(areas, prim, strict=True) if p == c]
        name = fingertip_name(c)
        d = design([a.area.points for a in members], params.tip)
        rows.append(store.fingertip_row(name, c, d, len(members)))
        flat_res = flat(params.tip, [a.area.points for a in members]).residuals
        for a, g, gf in zip(members, d.residuals, flat_res, strict=True):
            residual_rows.append({"area_id": a.area_id, "fingertip": name, "primitive": c,
                                  "gamma": float(g), "rms_mm": float(np.sqrt(g) * 1e3)})
            residual_rows.append({"area_id": a.area_id, "fingertip": "flat", "primitive": c,
                                  "gamma": float(gf), "rms_mm": float(np.sqrt(gf) * 1e3)})
        export_printables(run_dir, name, d)
    rows.append(store.fingertip_row("flat", None, base, 0))
    export_printables(run_dir, "flat", base)
    store.write_table(run_dir, "design_residuals",
                      store.rows_table("design_residuals", residual_rows))
    return store.write_table(run_dir, "fingertips", store.rows_table("fingertips", rows))


def export_printables(run_dir: Path, name: str, d: Design) -> None:
    """``fingertips/<name>.stl`` and ``.3mf`` (millimetres) for the printer."""
    mesh = solid(d)
    export_stl(mesh, Path(run_dir) / "fingertips" / f"{name}.stl")
    export_3mf(mesh, Path(run_dir) / "fingertips" / f"{name}.3mf", name=f"fingertip {name}")


@dataclass(frozen=True)
class EvaluateParams:
    """Parameters of the evaluate stage (recorded in the manifest).

    ``planner`` defaults to :class:`PlannerParams` with ``iterations=9``: the pipeline plans
    every (object, pair) of the benchmark (70 plans for K = 3), and 9 samples per range keep
    the default run within minutes on a laptop; an odd count puts α = β = 0 (the search
    frame's axes) on the first level's grid, where axis-aligned objects have their antipodal
    lines. Pass ``iterations=17`` for the finer grid.
    """

    planner: PlannerParams = field(default_factory=lambda: PlannerParams(iterations=9))
    stability: StabilityParams = field(default_factory=StabilityParams)
    #: Monte Carlo samples per grasp; 24 keeps the default run of 70 plans within about two
    #: minutes here (robustness() itself defaults to 200, for a study of a few grasps).
    robustness_samples: int = 24
    seed: int = DEFAULT_SEED
    pairs: tuple[tuple[str, str], ...] | None = None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def default_pairs(fingertips: list[str]) -> list[tuple[str, str]]:
    """Every unordered pair of the designed fingertips (I-I, I-II, ...), then the flat pair."""
    designed = [f for f in fingertips if f != "flat"]
    pairs = [(a, b) for i, a in enumerate(designed) for b in designed[i:]]
    return [*pairs, ("flat", "flat")]


def pair_name(a: str, b: str) -> str:
    return f"{a}-{b}"


def load_designs(run_dir: Path) -> dict[str, Design]:
    """The run's fingertip designs by name."""
    return {r["fingertip"]: store.design_from_row(r)
            for r in store.read_table(run_dir, "fingertips").to_pylist()}


def plan_object(run_dir: Path, obj: CatalogObject, pair: tuple[str, str],
                params: EvaluateParams) -> dict[str, Any]:
    """Plan one (object, fingertip pair) and persist it as its own part file, so finished work
    is never lost; a bad object fails its own plan with the reason in the row."""
    designs = load_designs(run_dir)
    name = pair_name(*pair)
    seed_gen = object_seed(params.seed, obj.name)  # same samples for every pair: paired tests
    seed = int(seed_gen.integers(2**31))
    points: list[dict[str, Any]] = []
    stab: list[dict[str, Any]] = []
    rob: list[dict[str, Any]] = []
    try:
        for tip in pair:
            if tip not in designs:
                raise TipforgeError(f"fingertip {tip!r} is not in the run's designs "
                                    f"({', '.join(designs)})")
        mesh = build_mesh(obj)
        result = plan(mesh, designs[pair[0]], designs[pair[1]], params.planner, rng=seed)
        row = store.plan_row(obj.name, name, pair[0], pair[1], result, seed)
        points = store.plan_points_rows(obj.name, name, result)
        if result.feasible:
            stab, rob = score_grasp(mesh, result, designs[pair[0]], designs[pair[1]],
                                    obj.name, name, params, seed)
    except TipforgeError as exc:
        row = store.plan_row(obj.name, name, pair[0], pair[1], None, seed, status="failed",
                             message=str(exc))
    parts = Path(run_dir) / "parts"
    key = f"{quote(obj.name, safe='')}__{quote(name, safe='')}"  # any object name is a file name
    store.write_table(parts, f"plans__{key}", store.rows_table("plans", [row]), schema="plans")
    store.write_table(parts, f"plan_points__{key}", store.rows_table("plan_points", points),
                      schema="plan_points")
    store.write_table(parts, f"stability__{key}", store.rows_table("stability", stab),
                      schema="stability")
    store.write_table(parts, f"robustness__{key}", store.rows_table("robustness", rob),
                      schema="robustness")
    return row


#: The paper's dynamometer limit (Fig 13): stored forces are uncapped; this is the capped copy.
DYNAMOMETER_LIMIT = 30.0


def score_grasp(mesh: Any, result: Any, tip_a: Design, tip_b: Design, obj: str, pair: str,
                params: EvaluateParams, seed: int) -> tuple[list[dict[str, Any]],
                                                            list[dict[str, Any]]]:
    """Pull test and robustness of a planned grasp → ``stability`` and ``robustness`` rows.
    The robustness seed depends on the object only, so every pair on an object meets the same
    perturbations (a paired comparison)."""
    sp = params.stability
    test = pull_test(mesh, result, tip_a, tip_b, sp, rng=seed)
    stab = [{"object": obj, "pair": pair, "direction": d, "break_force": f,
             "capped": min(f, DYNAMOMETER_LIMIT), "grip_force": sp.grip_force, "mu": sp.mu}
            for d, f in test.force.items()]
    rseed = int(object_seed(params.seed + 1, obj).integers(2**31))
    r = robustness(mesh, result, tip_a, tip_b, sp, samples=params.robustness_samples,
                   rng=rseed)
    rob = [{"object": obj, "pair": pair, "success": r.success, "mean_force": r.mean_force,
            "p5_force": r.p5_force, "pull": r.pull,
            "residual_rms_mm": (float(np.sqrt(np.nanmean(r.residuals) / 2) * 1e3)
                                if np.any(np.isfinite(r.residuals)) else None),
            "samples": r.samples, "seed": rseed}]
    return stab, rob


def merge_plans(run_dir: Path) -> Path:
    """Concatenate the per-(object, pair) part files into ``plans``, ``plan_points``,
    ``stability`` and ``robustness``."""
    parts = Path(run_dir) / "parts"
    for table in ("plan_points", "stability", "robustness", "plans"):
        files = sorted(parts.glob(f"{table}__*.parquet"))
        tables = [store.read_table(parts, f.stem, schema=table) for f in files]
        merged = (pa.concat_tables(tables) if tables
                  else store.rows_table(table, []))
        path = store.write_table(run_dir, table, merged)
    return path


def evaluate(run_dir: Path, benchmark: Catalog, params: EvaluateParams,
             progress: Callable[[str], None] | None = None) -> Path:
    """Plan every (benchmark object, fingertip pair) → ``plans``, ``plan_points``."""
    designs = load_designs(run_dir)
    pairs = list(params.pairs) if params.pairs else default_pairs(list(designs))
    jobs = [(obj, pair) for obj in benchmark.objects for pair in pairs]
    for k, (obj, pair) in enumerate(jobs):
        row = plan_object(run_dir, obj, pair, params)
        if progress is not None:
            progress(f"{obj.name} × {pair_name(*pair)} ({k + 1}/{len(jobs)}): {row['status']}"
                     + (f", {row['rms_mm']:.3f} mm RMS" if row["rms_mm"] is not None else "")
                     + (f", {row['message']}" if row["message"] else ""))
    return merge_plans(run_dir)


def manifest(catalogs: dict[str, Catalog], params: dict[str, Any], timings: dict[str, float],
             stages_missing: list[str]) -> dict[str, Any]:
    """A run manifest: parameters, seeds, catalog digests, versions, git revision, timings."""
    return {
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "catalogs": {k: {"name": c.name, "path": str(c.path), "sha256": c.digest}
                     for k, c in catalogs.items()},
        "parameters": params,
        "seed": params.get("design", {}).get("seed"),
        "versions": store.package_versions(),
        "git_revision": store.git_revision(),
        "timings_s": timings,
        "stages_not_implemented": stages_missing,
    }


def timed(timings: dict[str, float], name: str, fn: Callable[[], Any]) -> Any:
    """Run ``fn`` and record its wall time in seconds under ``name``."""
    t0 = time.perf_counter()
    out = fn()
    timings[name] = round(time.perf_counter() - t0, 4)
    return out


def paper_break_force(stab: Any) -> Any:
    """The paper's stability figure per (object, pair): the minimum break force over ±X^F,
    ±Z^F, from a ``stability`` table as a DataFrame; objects as rows, pairs as columns."""
    paper = stab[stab.direction.isin(PAPER_DIRECTIONS)]
    return paper.groupby(["object", "pair"]).break_force.min().unstack()


def stability_summary(run_dir: Path) -> list[str]:
    """The paper's comparison in words: on how many objects each designed pair beats the flat
    pair in break force (min over the paper's four directions) and in robustness."""
    stab = store.read_table(run_dir, "stability").to_pandas()
    rob = store.read_table(run_dir, "robustness").to_pandas()
    if stab.empty:
        return ["stability: no feasible grasp to test"]
    force = paper_break_force(stab)
    success = rob.set_index(["object", "pair"]).success.unstack()
    lines = []
    for pair in [p for p in force.columns if p != "flat-flat"]:
        if "flat-flat" not in force.columns:
            break
        both = force[[pair, "flat-flat"]].dropna()
        wins = int((both[pair] > both["flat-flat"]).sum())
        # robustness: the higher success probability; on a tie (both always hold) the higher
        # 5th-percentile break force under the same perturbations
        p5 = rob.set_index(["object", "pair"]).p5_force.unstack()
        rb = success[[pair, "flat-flat"]].dropna()
        better = (rb[pair] > rb["flat-flat"]) | ((rb[pair] == rb["flat-flat"]) & (
            p5.loc[rb.index, pair] > p5.loc[rb.index, "flat-flat"]))
        rwins = int(better.sum())
        lines.append(f"{pair} beats flat-flat: break force on {wins}/{len(both)} objects, "
                     f"robustness on {rwins}/{len(rb)}")
    return lines or ["stability: no designed pair to compare with the flat pair"]
