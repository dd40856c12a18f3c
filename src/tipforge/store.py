r"""The run store: one Parquet schema per table, atomic writes, validated reads, plan parts.

A run directory holds ``<table>.parquet`` files (the manifest is :mod:`tipforge.runs`'). Every
write goes to a temporary file in the same directory and is renamed into place
(:mod:`tipforge.atomic`), so a reader never sees half a table and a crash never destroys the
previous version. Every read checks the file against its table's schema: a truncated, foreign or
corrupt file is a :class:`tipforge.errors.StoreError` naming it. Tables are plain Parquet:
pyarrow, pandas or DuckDB read them.

File names derived from object names (plan parts, report figures) are :func:`file_key`\ s:
bounded and collision-free whatever the name.

The plan tables and ``physics_check`` hold a run's evaluations on every benchmark catalog, each
row's ``benchmark`` the catalog's name (null: written before the column): evaluating on a
catalog replaces its rows and keeps the others' (:mod:`tipforge.plan_parts`).
"""

from __future__ import annotations

import hashlib
import itertools
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from tipforge.atomic import write_atomic
from tipforge.checks import FloatArray
from tipforge.contact import rms_mm
from tipforge.errors import StoreError

VEC3 = pa.list_(pa.float64(), 3)
POINTS = pa.list_(VEC3)


def _schema(*fields: tuple[str, pa.DataType, bool], doc: str) -> pa.Schema:
    return pa.schema([pa.field(n, t, nullable=nullable) for n, t, nullable in fields],
                     metadata={"doc": doc})


#: Every table of a run, defined once. Non-nullable fields must be filled.
SCHEMAS: dict[str, pa.Schema] = {
    "contact_areas": _schema(
        ("area_id", pa.int32(), False),
        ("object", pa.string(), False),
        ("grasp", pa.string(), False),
        ("finger", pa.int8(), False),
        ("label", pa.string(), False),
        ("center", VEC3, False),
        ("normal", VEC3, False),
        ("pointing", VEC3, False),
        ("frame", pa.list_(pa.float64(), 9), False),
        ("n_points", pa.int32(), False),
        ("points", POINTS, False),
        doc="Training contact areas (eq. 1-2): points in the contact frame, metres; "
            "frame is the row-major 3x3 rotation with columns X^F, Y^F, Z^F.",
    ),
    "differences": _schema(
        ("i", pa.int32(), False),
        ("j", pa.int32(), False),
        ("gamma", pa.float64(), False),
        doc="Difference matrix γ (eq. 3) in long form, every ordered pair i != j, m².",
    ),
    "elbow": _schema(
        ("k", pa.int32(), False),
        ("w", pa.float64(), True),
        ("cost", pa.float64(), False),
        ("lower_bound", pa.float64(), False),
        ("optimal", pa.bool_(), False),
        ("status", pa.string(), False),
        ("method", pa.string(), False),
        ("expanded", pa.int64(), False),
        ("seconds", pa.float64(), False),
        ("chosen", pa.bool_(), False),
        doc="Elbow curve: per K the clustering's cost Σ_k Γ(Q_k) (m², ordered pairs), the mean "
            "pairwise in-class difference W (null when no class has a pair), whether the cost "
            "is proven optimal, and the K the knee rule chose.",
    ),
    "primitives": _schema(
        ("area_id", pa.int32(), False),
        ("primitive", pa.int32(), False),
        ("k", pa.int32(), False),
        doc="The chosen assignment of contact areas to contact primitives (classes numbered by "
            "first appearance).",
    ),
    "fingertips": _schema(
        ("fingertip", pa.string(), False),
        ("primitive", pa.int32(), True),
        ("degree_u", pa.int8(), False),
        ("degree_v", pa.int8(), False),
        ("control", pa.list_(pa.float64()), False),
        ("tip_width", pa.float64(), False),
        ("tip_length", pa.float64(), False),
        ("tip_depth", pa.float64(), False),
        ("n_areas", pa.int32(), False),
        ("objective", pa.float64(), False),
        ("initial_objective", pa.float64(), True),
        ("lsq_objective", pa.float64(), True),
        ("starts", pa.int32(), True),
        ("start_spread", pa.float64(), True),
        ("converged", pa.bool_(), False),
        ("status", pa.string(), False),
        ("iterations", pa.int32(), False),
        ("seconds", pa.float64(), False),
        doc="Fingertip designs: 'I', 'II', ... by primitive, and the 'flat' baseline (primitive "
            "null). control is the row-major (m+1, n+1, 3) control grid in the contact frame, "
            "metres; objective is eq. 10 over the member areas, m²; lsq_objective is eq. 10 of "
            "the bounded least-squares fit (the design never exceeds it); starts is the number "
            "of local optimisations run (starts and basin hops) and start_spread the relative "
            "spread of their optima, (worst - best) / best.",
    ),
    "design_residuals": _schema(
        ("area_id", pa.int32(), False),
        ("fingertip", pa.string(), False),
        ("surface", pa.string(), False),
        ("primitive", pa.int32(), False),
        ("gamma", pa.float64(), False),
        ("rms_mm", pa.float64(), False),
        doc="γ of every training area (Fig 7), m², and the RMS height error √γ in millimetres, "
            "against three surfaces: surface 'designed' (its primitive's fingertip, eq. 10 by "
            "SQP), 'least-squares' (the bounded least-squares Bézier fit to the same member "
            "areas, the convex baseline the design never exceeds in sum) and 'flat' (the "
            "paper's baseline; fingertip 'flat').",
    ),
    "plans": _schema(
        ("object", pa.string(), False),
        ("pair", pa.string(), False),
        ("tip_a", pa.string(), False),
        ("tip_b", pa.string(), False),
        ("status", pa.string(), False),
        ("message", pa.string(), False),
        ("feasible", pa.bool_(), False),
        ("cost", pa.float64(), True),
        ("gamma_a", pa.float64(), True),
        ("gamma_b", pa.float64(), True),
        ("rms_mm", pa.float64(), True),
        ("alpha", pa.float64(), True),
        ("beta", pa.float64(), True),
        ("t", pa.float64(), True),
        ("c1", VEC3, True),
        ("c2", VEC3, True),
        ("n1", VEC3, True),
        ("n2", VEC3, True),
        ("pointing", VEC3, True),
        ("swapped", pa.bool_(), True),
        ("centre", VEC3, True),
        ("mode", pa.string(), False),
        ("gripper", pa.string(), True),
        ("objective", pa.float64(), True),
        ("com_distance", pa.float64(), True),
        ("opening", pa.float64(), True),
        ("opening_margin", pa.float64(), True),
        ("collision_free", pa.bool_(), True),
        ("clearance", pa.float64(), True),
        ("lines", pa.list_(pa.int64()), False),
        ("feasible_lines", pa.list_(pa.int64()), False),
        ("evaluated", pa.list_(pa.int64()), False),
        ("scored", pa.list_(pa.int64()), False),
        ("rejected", pa.list_(pa.int64()), False),
        ("seconds", pa.float64(), False),
        ("seed", pa.int64(), False),
        ("run_id", pa.string(), False),
        ("benchmark", pa.string(), True),
        doc="One planned grasp per (object, fingertip pair) (eq. 12): status 'ok', 'infeasible' "
            "(no candidate passed the feasibility tests and the gripper's check), 'too large' "
            "(a convex object wider in every direction than the gripper opens: not planned), "
            "'failed' (bad input: message says why) or 'error' (a bug: its traceback is in the "
            "log); swapped means tip_a is on c2; rms_mm is √(cost/2), "
            "the mean RMS height error per finger; mode is the planner's ('paper': Algorithm "
            "2 to the letter; 'realistic': the gripper model); objective is the cost plus the "
            "centre-of-mass term; com_distance the centre of mass's distance to the grasp axis "
            "(m); opening what the gripper opens to (m: the blade gap with a gripper, |c1 - c2| "
            "without) and opening_margin how far inside its limits; collision_free and "
            "clearance (m, a certified lower bound of the object's distance to the gripper's "
            "rigid bodies, negative within the tolerance) the gripper's check; per-level counts "
            "as lists (pairs that passed the feasibility tests in feasible_lines, candidates "
            "the gripper's check refused in rejected); run_id names the run that computed the "
            "row (a re-run that reused it keeps the original's).",
    ),
    "stability": _schema(
        ("object", pa.string(), False),
        ("pair", pa.string(), False),
        ("direction", pa.string(), False),
        ("break_force", pa.float64(), False),
        ("capped", pa.float64(), False),
        ("grip_force", pa.float64(), False),
        ("mu", pa.float64(), False),
        ("equilibrium", pa.bool_(), True),
        ("squeeze", pa.float64(), True),
        ("settled_mm", pa.float64(), True),
        ("settled_deg", pa.float64(), True),
        ("turn_deg", pa.float64(), True),
        ("benchmark", pa.string(), True),
        doc="Pull-test break force per direction of the first finger's frame (N, uncapped) "
            "and capped at the paper's 30 N dynamometer limit, from the object's rest pose "
            "after closing, the object free to move and turn (six degrees of freedom); "
            "equilibrium False (every force 0) when there is none (the object is squeezed out "
            "under no load); squeeze is the net force at closing (N), settled_mm and "
            "settled_deg how far the object moved and turned to rest, turn_deg how far it had "
            "turned from rest when that pull broke.",
    ),
    "robustness": _schema(
        ("object", pa.string(), False),
        ("pair", pa.string(), False),
        ("success", pa.float64(), False),
        ("success_low", pa.float64(), True),
        ("success_high", pa.float64(), True),
        ("mean_force", pa.float64(), False),
        ("p5_force", pa.float64(), False),
        ("pull", pa.float64(), False),
        ("residual_rms_mm", pa.float64(), True),
        ("samples", pa.int32(), False),
        ("seed", pa.int64(), False),
        ("forces", pa.list_(pa.float64()), True),
        ("benchmark", pa.string(), True),
        doc="Monte Carlo over positioning error and friction: probability of resisting the "
            "stated pull (N; default the paper's 30 N) in every paper direction with its 95 % "
            "Wilson interval (success_low, success_high), mean and 5th percentile of the minimum "
            "break force (N; a pull that holds the load stops there), mean RMS height error "
            "√(γ/2) of the perturbed contacts (mm), and each sample's least break force "
            "(forces, N: the paired outcomes of the McNemar test against flat); the same seed "
            "per object for every pair (paired).",
    ),
    "physics_check": _schema(
        ("object", pa.string(), False),
        ("pair", pa.string(), False),
        ("direction", pa.string(), False),
        ("model_force", pa.float64(), False),
        ("mujoco_force", pa.float64(), False),
        ("mujoco_equilibrium", pa.bool_(), False),
        ("sink_mm", pa.float64(), False),
        ("seconds", pa.float64(), False),
        ("benchmark", pa.string(), True),
        doc="The pull test in MuJoCo beside the model's (tipforge.physics), per plan and paper "
            "direction, N; sink_mm is how far MuJoCo's pads sank at rest, seconds the "
            "simulation time per direction.",
    ),
    "coverage": _schema(
        ("object", pa.string(), False),
        ("pair", pa.string(), False),
        ("tip_a", pa.string(), False),
        ("tip_b", pa.string(), False),
        ("load_n", pa.float64(), True),
        ("mass_kg", pa.float64(), True),
        ("mass_source", pa.string(), False),
        ("least_break_n", pa.float64(), True),
        ("margin", pa.float64(), True),
        ("covered", pa.bool_(), False),
        ("reason", pa.string(), False),
        doc="Which pair covers which object (tipforge.coverage): its plan feasible, free of "
            "the gripper, held at rest and resisting load_n (N) in every paper direction; "
            "mass_kg and where it came from (catalog, volume, hull volume; fixed: a given "
            "load; no load: why the object has none), the least break force over the "
            "paper directions (N), the margin least_break_n / load_n, and why a pair does "
            "not cover (empty where it does).",
    ),
    "recommendation": _schema(
        ("question", pa.string(), False),
        ("mounts", pa.int32(), True),
        ("prints", pa.int32(), True),
        ("method", pa.string(), False),
        ("asked", pa.bool_(), False),
        ("objective", pa.string(), False),
        ("pairs", pa.list_(pa.string()), False),
        ("holds", pa.list_(pa.int32()), False),
        ("designs", pa.list_(pa.string()), False),
        ("covered", pa.int32(), False),
        ("objects", pa.int32(), False),
        ("uncovered", pa.list_(pa.string()), False),
        ("margin", pa.float64(), False),
        ("optimal", pa.bool_(), True),
        ("gap", pa.int32(), False),
        ("load_rule", pa.string(), False),
        doc="Which pairs to mount and which designs to print (tipforge.recommendation): per "
            "question (mounts: M pairs, every design printed; prints: N designs, flat free) "
            "and budget, the exact answer (an integer program, HiGHS; optimal: proven) and "
            "the greedy one (optimal null), the pairs chosen and how many objects each holds "
            "(as the best chosen pair for them), the designs to print, objects covered of "
            "all, those not covered, the margin (sum over covered objects of log2 of the best "
            "chosen pair's least break force over the load), gap (objects the exact answer "
            "covers beyond greedy) and the load rule; asked marks the budgets asked for, the "
            "other rows are the coverage curve (objective: coverage only).",
    ),
    "sweep": _schema(
        ("k", pa.int32(), False),
        ("run_id", pa.string(), False),
        ("prints", pa.int32(), False),
        ("covered", pa.int32(), False),
        ("objects", pa.int32(), False),
        ("greedy_covered", pa.int32(), False),
        ("designs", pa.list_(pa.string()), False),
        ("optimal", pa.bool_(), False),
        doc="A K sweep (tipforge.sweep): per number of primitives K (its run run_id) and "
            "number of designs printed, the objects held by the exact recommendation (of "
            "all), the greedy one's, the designs printed, and whether HiGHS proved it.",
    ),
    "plan_points": _schema(
        ("object", pa.string(), False),
        ("pair", pa.string(), False),
        ("level", pa.int8(), False),
        ("point", VEC3, False),
        ("benchmark", pa.string(), True),
        doc="Contacts of the feasible lines searched per level (Fig 5).",
    ),
}


#: Columns added since a table was first written, and what an older table holds in their place:
#: a derivation from its other columns, else nulls (the column is nullable). Older runs read,
#: report and index as before; nothing is written back.
DERIVED_COLUMNS: dict[tuple[str, str], Callable[[pa.Table], pa.Array]] = {
    ("design_residuals", "surface"): lambda t: pa.array(
        ["flat" if f == "flat" else "designed" for f in t.column("fingertip").to_pylist()],
        pa.string()),
}
ADDED_COLUMNS = {
    "fingertips": ("lsq_objective", "starts", "start_spread"),
    "design_residuals": ("surface",),
    "plans": ("benchmark",),
    "plan_points": ("benchmark",),
    "stability": ("equilibrium", "squeeze", "settled_mm", "settled_deg", "turn_deg",
                  "benchmark"),
    "robustness": ("success_low", "success_high", "forces", "benchmark"),
    "physics_check": ("benchmark",),
}


def _upgraded(name: str, table: pa.Table) -> pa.Table:
    for column in ADDED_COLUMNS.get(name, ()):
        if column in table.column_names:
            continue
        derive = DERIVED_COLUMNS.get((name, column))
        field = SCHEMAS[name].field(column)
        values = derive(table) if derive else pa.nulls(table.num_rows, field.type)
        table = table.append_column(field.name, values)
    return table


def check_table(name: str, table: pa.Table) -> pa.Table:
    """Return ``table`` cast to the schema of ``name``; raise ``StoreError`` if it does not fit."""
    if name not in SCHEMAS:
        raise StoreError(f"unknown table {name!r} (known: {', '.join(sorted(SCHEMAS))})")
    schema = SCHEMAS[name]
    table = _upgraded(name, table)
    got, want = set(table.column_names), set(schema.names)
    if got != want:
        extra, missing = sorted(got - want), sorted(want - got)
        raise StoreError(f"table {name!r}: columns differ from the schema "
                         f"(missing {missing}, unexpected {extra})")
    for f in schema:
        if not f.nullable and table.column(f.name).null_count:
            raise StoreError(f"table {name!r}: column {f.name!r} has "
                             f"{table.column(f.name).null_count} missing values")
    try:
        table = table.select(schema.names).cast(schema)
    except (pa.ArrowException, ValueError, TypeError) as exc:
        raise StoreError(f"table {name!r}: does not fit its schema: {exc}") from exc
    return table.replace_schema_metadata(schema.metadata)


def write_table(run_dir: str | Path, name: str, table: pa.Table,
                schema: str | None = None) -> Path:
    """Validate ``table`` against its schema and write ``run_dir/name.parquet`` atomically.

    ``schema`` names the schema when the file name differs (per-task part files)."""
    checked = check_table(schema or name, table)
    return write_atomic(Path(run_dir) / f"{name}.parquet",
                        lambda tmp: pq.write_table(checked, tmp))


def read_table(run_dir: str | Path, name: str, schema: str | None = None) -> pa.Table:
    """Read ``run_dir/name.parquet`` and check it against its schema (``schema`` or ``name``):
    a missing, unreadable or foreign file is a :class:`StoreError` naming the file and what is
    wrong."""
    path = Path(run_dir) / f"{name}.parquet"
    if not path.is_file():
        raise StoreError(f"table {name!r} not found in run directory {str(run_dir)!r}")
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise StoreError(f"{path}: not a readable Parquet table: {str(exc)[:200]}") from None
    try:
        return check_table(schema or name, table)
    except StoreError as exc:
        raise StoreError(f"{path}: {exc}") from None


def read_table_at(path: str | Path, schema: str) -> pa.Table:
    """A table given by its file path (``<run>/<name>.parquet``), checked against ``schema``."""
    p = Path(path)
    return read_table(p.parent, p.stem, schema=schema)


#: Longest readable part of a file key (the rest of the name is in its digest).
FILE_KEY_TEXT = 40


def file_key(name: str) -> str:
    """A file-name key for any name (an object's, which a catalog may make 300 characters
    long or write in any script): its ASCII letters, digits, '-' and '_' cut to
    ``FILE_KEY_TEXT`` characters, then ten hex digits of its sha256, so keys stay under 52
    characters and two names never share one."""
    text = re.sub(r"[^A-Za-z0-9_-]+", "-", name).strip("-")[:FILE_KEY_TEXT] or "object"
    return f"{text}-{hashlib.sha256(name.encode('utf-8')).hexdigest()[:10]}"


def points_array(arrays: Sequence[np.ndarray]) -> pa.Array:
    """A list<fixed_size_list<float64, 3>> Arrow array from (n_i, 3) float arrays."""
    counts = np.array([len(a) for a in arrays], dtype=np.int32)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    flat = (np.concatenate([np.asarray(a, dtype=np.float64).reshape(-1) for a in arrays])
            if arrays else np.zeros(0))
    values = pa.FixedSizeListArray.from_arrays(pa.array(flat, pa.float64()), 3)
    return pa.ListArray.from_arrays(pa.array(offsets, pa.int32()), values)


def points_from_column(column: pa.ChunkedArray | pa.Array) -> list[FloatArray]:
    """Inverse of :func:`points_array`: one (n_i, 3) float array per row (exact float64)."""
    arr = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    offsets = arr.offsets.to_numpy()
    flat = arr.flatten().flatten().to_numpy(zero_copy_only=False).reshape(-1, 3)
    base = offsets[0]
    return [flat[a - base:b - base].copy() for a, b in itertools.pairwise(offsets)]


def vectors_from_column(column: pa.ChunkedArray | pa.Array, width: int = 3) -> FloatArray:
    """A fixed-size-list column as an (n, width) float array."""
    arr = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    return arr.flatten().to_numpy(zero_copy_only=False).reshape(-1, width)


def differences_table(gamma: np.ndarray) -> pa.Table:
    """The (N, N) difference matrix as the long-form ``differences`` table (all i != j)."""
    g = np.asarray(gamma, dtype=np.float64)
    i, j = np.nonzero(~np.eye(len(g), dtype=bool))
    return pa.table({"i": pa.array(i, pa.int32()), "j": pa.array(j, pa.int32()),
                     "gamma": pa.array(g[i, j], pa.float64())})


def gamma_from_table(table: pa.Table, n: int | None = None) -> FloatArray:
    """The ``differences`` table back as an (N, N) matrix (zero diagonal)."""
    i = table.column("i").to_numpy()
    j = table.column("j").to_numpy()
    size = int(n) if n is not None else (int(max(i.max(), j.max())) + 1 if len(i) else 0)
    out = np.zeros((size, size), dtype=np.float64)
    out[i, j] = table.column("gamma").to_numpy()
    return out


# --- contact areas ----------------------------------------------------------------------------

def areas_table(areas: Sequence[Any]) -> pa.Table:
    """Training areas (:class:`tipforge.training.TrainingArea`) as the ``contact_areas`` table."""
    def vec(rows: list[np.ndarray], width: int = 3) -> pa.Array:
        flat = np.asarray(rows, dtype=np.float64).reshape(-1)
        return pa.FixedSizeListArray.from_arrays(pa.array(flat, pa.float64()), width)

    return pa.table({
        "area_id": pa.array([a.area_id for a in areas], pa.int32()),
        "object": pa.array([a.object for a in areas], pa.string()),
        "grasp": pa.array([a.grasp for a in areas], pa.string()),
        "finger": pa.array([a.finger for a in areas], pa.int8()),
        "label": pa.array([a.label for a in areas], pa.string()),
        "center": vec([a.center for a in areas]),
        "normal": vec([a.normal for a in areas]),
        "pointing": vec([a.pointing for a in areas]),
        "frame": vec([a.area.frame.reshape(-1) for a in areas], 9),
        "n_points": pa.array([len(a.area.points) for a in areas], pa.int32()),
        "points": points_array([a.area.points for a in areas]),
    })


def areas_from_table(table: pa.Table) -> list[Any]:
    """The ``contact_areas`` table back as training areas (identical float64 arrays).

    ``ContactArea.indices`` (rows of the sampled cloud) are not stored; they come back empty.
    """
    from tipforge.contact import ContactArea
    from tipforge.training import TrainingArea

    points = points_from_column(table.column("points"))
    centers = vectors_from_column(table.column("center"))
    normals = vectors_from_column(table.column("normal"))
    pointings = vectors_from_column(table.column("pointing"))
    frames = vectors_from_column(table.column("frame"), 9).reshape(-1, 3, 3)
    cols = {k: table.column(k).to_pylist() for k in ("area_id", "object", "grasp", "finger",
                                                    "label")}
    return [
        TrainingArea(
            area_id=cols["area_id"][k], object=cols["object"][k], grasp=cols["grasp"][k],
            finger=cols["finger"][k], label=cols["label"][k], center=centers[k],
            normal=normals[k], pointing=pointings[k],
            area=ContactArea(points=points[k], center=centers[k], frame=frames[k],
                             indices=np.zeros(0, dtype=np.int64)),
        )
        for k in range(table.num_rows)
    ]


def elbow_table(result: Any) -> pa.Table:
    """A :class:`tipforge.clustering.Elbow` as the ``elbow`` table."""
    cl = result.clusterings
    w = [None if not np.isfinite(x) else float(x) for x in result.w]
    return pa.table({
        "k": pa.array([c.k for c in cl], pa.int32()),
        "w": pa.array(w, pa.float64()),
        "cost": pa.array([c.cost for c in cl], pa.float64()),
        "lower_bound": pa.array([c.lower_bound for c in cl], pa.float64()),
        "optimal": pa.array([c.optimal for c in cl], pa.bool_()),
        "status": pa.array([c.status for c in cl], pa.string()),
        "method": pa.array([c.method for c in cl], pa.string()),
        "expanded": pa.array([c.expanded for c in cl], pa.int64()),
        "seconds": pa.array([c.seconds for c in cl], pa.float64()),
        "chosen": pa.array([c.k == result.chosen for c in cl], pa.bool_()),
    })


def primitives_table(area_ids: Sequence[int], labels: np.ndarray, k: int) -> pa.Table:
    """The chosen assignment as the ``primitives`` table."""
    return pa.table({
        "area_id": pa.array(list(area_ids), pa.int32()),
        "primitive": pa.array(np.asarray(labels), pa.int32()),
        "k": pa.array([k] * len(area_ids), pa.int32()),
    })


def design_from_row(row: Mapping[str, Any]) -> Any:
    """A ``fingertips`` table row back as a :class:`tipforge.fingertip.Design`."""
    from tipforge.contact import TipShape
    from tipforge.fingertip import Design

    shape = (int(row["degree_u"]) + 1, int(row["degree_v"]) + 1, 3)
    return Design(control=np.asarray(row["control"], dtype=np.float64).reshape(shape),
                  tip=TipShape(row["tip_width"], row["tip_length"], row["tip_depth"]),
                  residuals=np.zeros(0), objective=float(row["objective"]),
                  converged=bool(row["converged"]), status=str(row["status"]),
                  iterations=int(row["iterations"]), seconds=float(row["seconds"]),
                  lsq_objective=(float("nan") if row.get("lsq_objective") is None
                                 else float(row["lsq_objective"])))


#: The paper's fingertip names, I, II, III, ... by primitive.
ROMAN = ("I", "II", "III", "IV", "V", "VI", "VII", "VIII", "IX", "X", "XI", "XII")


def fingertip_name(primitive: int) -> str:
    """The paper's fingertip names: I, II, III, ... by primitive (then F13, F14, ...)."""
    return ROMAN[primitive] if primitive < len(ROMAN) else f"F{primitive + 1}"


def load_designs(fingertips_path: str | Path) -> dict[str, Any]:
    """The fingertip designs of a ``fingertips`` table by name."""
    return {r["fingertip"]: design_from_row(r)
            for r in read_table_at(fingertips_path, "fingertips").to_pylist()}


def fingertip_names(fingertips_path: str | Path) -> list[str]:
    """The fingertips of a ``fingertips`` table, designed ones first, then flat."""
    return read_table_at(fingertips_path, "fingertips").column("fingertip").to_pylist()


def fingertip_row(name: str, primitive: int | None, design: Any, n_areas: int) -> dict[str, Any]:
    """One ``fingertips`` row from a design."""
    c = np.asarray(design.control)
    init = design.initial_objective
    optima = np.asarray(getattr(design, "start_objectives", ()), dtype=np.float64)
    return {"fingertip": name, "primitive": primitive, "degree_u": c.shape[0] - 1,
            "degree_v": c.shape[1] - 1, "control": c.reshape(-1).tolist(),
            "tip_width": design.tip.width, "tip_length": design.tip.length,
            "tip_depth": design.tip.depth, "n_areas": n_areas,
            "objective": float(design.objective),
            "initial_objective": None if not np.isfinite(init) else float(init),
            "lsq_objective": _finite_or_none(getattr(design, "lsq_objective", float("nan"))),
            "starts": len(optima),
            "start_spread": (None if len(optima) == 0 or optima.min() <= 0
                             else float((optima.max() - optima.min()) / optima.min())),
            "converged": bool(design.converged), "status": design.status,
            "iterations": int(design.iterations), "seconds": float(design.seconds)}


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def rows_table(name: str, rows: Sequence[Mapping[str, Any]]) -> pa.Table:
    """Rows (dicts) as a table of the named schema."""
    schema = SCHEMAS[name]
    return pa.Table.from_pylist(list(rows), schema=schema)


def plan_row(obj: str, pair: str, tip_a: str, tip_b: str, plan: Any, seed: int,
             status: str | None = None, message: str = "", mode: str = "realistic",
             gripper: str | None = None) -> dict[str, Any]:
    """One ``plans`` row from a :class:`tipforge.planner.GraspPlan` (or a failure: plan None,
    with the mode and gripper it was planned for)."""
    def vec(x: Any) -> list[float] | None:
        return None if x is None else [float(v) for v in x]

    def num(x: Any) -> float | None:
        return None if x is None else float(x)

    best = None if plan is None else plan.best
    levels = [] if plan is None else list(plan.levels)
    row: dict[str, Any] = {
        "object": obj, "pair": pair, "tip_a": tip_a, "tip_b": tip_b,
        "status": status or ("ok" if best is not None else "infeasible"),
        "message": message or ("" if plan is None else plan.note),
        "feasible": best is not None,
        "mode": mode if plan is None else plan.mode,
        "gripper": gripper if plan is None else plan.gripper,
        **{k: [c[k] for c in levels] for k in ("lines", "feasible_lines", "evaluated", "scored",
                                               "rejected")},
        "seconds": 0.0 if plan is None else float(plan.seconds), "seed": int(seed),
    }
    for k in ("cost", "gamma_a", "gamma_b", "alpha", "beta", "t", "objective", "com_distance",
              "opening", "opening_margin", "clearance"):
        row[k] = None if best is None else num(getattr(best, k))
    row["rms_mm"] = None if best is None else rms_mm(best.cost, fingers=2)
    for k in ("c1", "c2", "n1", "n2", "pointing", "centre"):
        row[k] = None if best is None else vec(getattr(best, k))
    row["swapped"] = None if best is None else bool(best.swapped)
    row["collision_free"] = None if best is None or best.collision_free is None else bool(
        best.collision_free)
    return row


def plan_points_rows(obj: str, pair: str, plan: Any) -> list[dict[str, Any]]:
    """``plan_points`` rows: the searched contacts of every level."""
    rows = []
    for level, pts in enumerate(plan.searched):
        for p in np.asarray(pts):
            rows.append({"object": obj, "pair": pair, "level": level + 1,
                         "point": [float(v) for v in p]})
    return rows


# --- plan parts ---------------------------------------------------------------------------------

#: The tables of one (object, pair) plan; ``plans`` is written last, so its part means the others
#: are complete.
PLAN_TABLES = ("plans", "plan_points", "stability", "robustness")

def resolve_root(root: str | Path) -> Path:
    """A run root given as a path or a ``file://`` URL, as a local path.

    Other fsspec/pyarrow file-system URLs (``s3://``, ``gs://``, ...) are not supported yet:
    the atomic-rename guarantee of :func:`write_table` is a local-file-system one. They raise a
    :class:`StoreError` naming the scheme rather than writing somewhere unexpected."""
    text = str(root)
    if "://" not in text:
        return Path(text)
    from fsspec.core import split_protocol
    from fsspec.implementations.local import LocalFileSystem

    scheme, _ = split_protocol(text)
    if scheme not in LocalFileSystem.protocol:  # ("file", "local")
        raise StoreError(f"run root {text!r}: the {scheme}:// file system is not supported yet "
                         f"(only local paths and file:// URLs)")
    return Path(LocalFileSystem._strip_protocol(text))
