r"""The run store: atomic writes and validated reads of the tables (:mod:`tipforge.app.schemas`).

A run directory holds ``<table>.parquet`` files (the manifest is :mod:`tipforge.app.runs`'). Every
write goes to a temporary file in the same directory and is renamed into place
(:mod:`tipforge.atomic`), so a reader never sees half a table and a crash never destroys the
previous version. Every read checks the file against its table's schema: a truncated, foreign or
corrupt file is a :class:`tipforge.errors.StoreError` naming it. Tables are plain Parquet:
pyarrow, pandas or DuckDB read them.

File names derived from object names (plan parts, report figures) are :func:`file_key`\ s:
bounded and collision-free whatever the name.

The plan tables and ``physics_check`` hold a run's evaluations on every benchmark catalog, each
row's ``benchmark`` the catalog's name (null: written before the column): evaluating on a
catalog replaces its rows and keeps the others' (:mod:`tipforge.app.plan_parts`).
"""

from __future__ import annotations

import hashlib
import itertools
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from tipforge.app.schemas import ADDED_COLUMNS, DERIVED_COLUMNS, KEYS, POINTS, SCHEMAS, VEC3
from tipforge.atomic import write_atomic
from tipforge.checks import FloatArray
from tipforge.contact import rms_mm
from tipforge.errors import StoreError

__all__ = ["POINTS", "SCHEMAS", "VEC3"]  # the schemas' home is tipforge.app.schemas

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


def repeated_key(name: str, table: pa.Table) -> str:
    """The first key (:data:`tipforge.app.schemas.KEYS`) that two rows of ``table`` (checked
    as table ``name``) share, as ``column=value`` text; "" when every row's key is its own."""
    keys = KEYS.get(name)
    if not keys or table.num_rows < 2:
        return ""
    counts = table.select(list(keys)).group_by(list(keys)).aggregate([([], "count_all")])
    repeated = counts.filter(pc.greater(counts.column("count_all"), 1))
    if not repeated.num_rows:
        return ""
    first = repeated.slice(0, 1).to_pylist()[0]
    return ", ".join(f"{k}={first[k]!r}" for k in keys) + f" ({first['count_all']} rows)"


def write_table(run_dir: str | Path, name: str, table: pa.Table,
                schema: str | None = None) -> Path:
    """Validate ``table`` against its schema and write ``run_dir/name.parquet`` atomically.

    ``schema`` names the schema when the file name differs (per-task part files)."""
    checked = check_table(schema or name, table)
    repeated = repeated_key(schema or name, checked)
    if repeated:  # the tables written are made here, from tables checked on reading: a bug
        raise ValueError(f"table {schema or name!r} to write repeats a key: {repeated}")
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
        table = check_table(schema or name, table)
    except StoreError as exc:
        raise StoreError(f"{path}: {exc}") from None
    repeated = repeated_key(schema or name, table)
    if repeated:
        raise StoreError(f"{path}: table {schema or name!r}: rows repeat the key "
                         f"({', '.join(KEYS[schema or name])}): {repeated}")
    if (schema or name) == "fingertips":
        check_fingertip_names(table, path)
    return table


def check_fingertip_names(table: pa.Table, path: Path) -> None:
    """Every fingertip of a ``fingertips`` table is named as tipforge names it (its
    primitive's :func:`fingertip_name`, or "flat" without one): names read back become file
    names (``tipforge export``), so a renamed row such as ``../../x`` is refused, naming it."""
    for row in table.select(["fingertip", "primitive"]).to_pylist():
        name, primitive = row["fingertip"], row["primitive"]
        want = "flat" if primitive is None else fingertip_name(int(primitive))
        if name != want:
            raise StoreError(f"{path}: table 'fingertips': fingertip {name[:80]!r} of "
                             f"primitive {primitive} should be named {want!r}")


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


def designs_of(fingertips: pa.Table) -> dict[str, Any]:
    """The fingertip designs of a ``fingertips`` table by name, in its order."""
    return {r["fingertip"]: design_from_row(r) for r in fingertips.to_pylist()}


def load_designs(fingertips_path: str | Path) -> dict[str, Any]:
    """The fingertip designs of a ``fingertips`` table file by name."""
    return designs_of(read_table_at(fingertips_path, "fingertips"))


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
    fit = None if plan is None else plan.best_fit
    row["holds_n"] = None if best is None else num(best.holds)
    row["best_fit_rms_mm"] = None if fit is None else rms_mm(fit.cost, fingers=2)
    row["best_fit_holds_n"] = None if fit is None else num(fit.holds)
    row["best_fit_com_distance"] = None if fit is None else float(fit.com_distance)
    # the passed-over grasp itself, where it is not the returned one (the physics check pulls
    # both in MuJoCo: the choice by holding must not rest on the model's errors)
    other = fit is not None and best is not None and (
        not np.array_equal(fit.c1, best.c1) or not np.array_equal(fit.c2, best.c2)
        or not np.array_equal(fit.pointing, best.pointing))
    for k in ("c1", "c2", "n1", "n2", "pointing"):
        row[f"best_fit_{k}"] = vec(getattr(fit, k)) if other else None
    row["best_fit_swapped"] = bool(fit.swapped) if other and fit is not None else None
    row["swapped"] = None if best is None else bool(best.swapped)
    row["collision_free"] = None if best is None or best.collision_free is None else bool(
        best.collision_free)
    # planned on a mesh unless the evaluate stage says how the object was seen
    row.update(perception="mesh", truth_touched=None, truth_rms_mm=None,
               truth_collision_free=None, truth_clearance=None, truth_shift_mm=None)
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
    """A run root given as a path or a ``file://`` URL (RFC 8089: ``file:///abs/path`` or
    ``file://localhost/abs/path``, percent-escapes decoded), as a local path.

    A ``file://`` URL naming another host, and other file-system URLs (``s3://``, ``gs://``,
    ...), are not supported: the atomic-rename guarantee of :func:`write_table` is a local
    file system's. They raise a :class:`StoreError` naming the host or the scheme rather than
    writing somewhere unexpected (``file://otherhost/x`` is not ``./otherhost/x``)."""
    text = str(root)
    if "://" not in text:
        return Path(text)
    from urllib.parse import unquote, urlsplit

    url = urlsplit(text)
    scheme = url.scheme.lower()
    if scheme not in ("file", "local"):
        raise StoreError(f"run root {text[:200]!r}: the {scheme}:// file system is not "
                         f"supported yet (only local paths and file:// URLs)")
    if url.netloc not in ("", "localhost"):
        raise StoreError(f"run root {text[:200]!r}: a file:// URL of another host "
                         f"({url.netloc[:80]!r}) is not supported; write file:///path for a "
                         f"path on this machine")
    if url.query or url.fragment:
        raise StoreError(f"run root {text[:200]!r}: expected a file:// URL without '?' or "
                         f"'#' parts (percent-encode them as %3F and %23)")
    return Path(unquote(url.path) or "/")
