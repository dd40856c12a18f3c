"""Which objects a fingertip pair holds: an object is *covered* by a pair when its plan is
feasible, free of the gripper's bodies, held at rest, and resists the object's load in every
direction (the pull test, :mod:`tipforge.stability`).

The load is the object's weight times a safety factor (``defaults.LOAD_SAFETY_FACTOR``), its
mass from the catalog's ``mass`` or, where the entry states none, its volume times a default
density (``defaults.OBJECT_DENSITY``); or a fixed load for every object. The paper's 30 N is
its dynamometer's limit, not a load: flat pads hold 2 μ F = 20 N at most.

Pure: tables (pandas frames of the run's ``plans`` and ``stability``) and catalog objects in,
a frame of one row per (object, pair) out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from tipforge.catalog import CatalogObject, show
from tipforge.defaults import GRAVITY, LOAD_SAFETY_FACTOR, OBJECT_DENSITY
from tipforge.errors import TipforgeError
from tipforge.stability import DIRECTIONS


class CoverageError(TipforgeError):
    """Bad parameters of the coverage: a load, a safety factor or a density out of range."""


def _positive(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            math.isfinite(value) and value > 0):
        raise CoverageError(f"recommend: expected {what} a finite number > 0, got "
                            f"{show(value)}")
    return float(value)


@dataclass(frozen=True)
class LoadRule:
    """The load a grasp must hold (N): ``load`` for every object, or (``load`` None) the
    object's weight times ``safety_factor``, its mass from the catalog or its volume ×
    ``density`` (kg/m³)."""

    load: float | None = None
    safety_factor: float = LOAD_SAFETY_FACTOR
    density: float = OBJECT_DENSITY

    def __post_init__(self) -> None:
        if self.load is not None:
            _positive(self.load, "the load (N)")
        _positive(self.safety_factor, "the safety factor")
        _positive(self.density, "the density (kg/m³)")

    def describe(self) -> str:
        if self.load is not None:
            return f"a fixed {self.load:g} N"
        return (f"{self.safety_factor:g} × the weight (mass from the catalog, else volume × "
                f"{self.density:g} kg/m³)")


@dataclass(frozen=True)
class ObjectLoad:
    """An object's load (N), its mass (kg; None under a fixed load) and where the mass came
    from: "catalog", "volume" (a closed mesh), "hull volume" (an open scan: its convex hull,
    an upper bound) or "fixed"; an object whose mesh cannot be built has no load (None) and
    the reason as its source."""

    name: str
    load: float | None
    mass: float | None
    source: str


def object_volume(mesh: Any) -> tuple[float, str]:
    """(m³, how): a closed mesh's own volume, else its convex hull's (an upper bound, so the
    load errs heavy)."""
    if mesh.is_watertight and mesh.volume > 0:
        return float(mesh.volume), "volume"
    with np.errstate(invalid="ignore", divide="ignore"):  # a flat hull's centre of mass is 0/0
        hull = float(mesh.convex_hull.volume)
    if not hull > 0:
        raise CoverageError(f"a flat mesh encloses no volume (its convex hull: {hull:g} m³): "
                            f"give the object a mass")
    return hull, "hull volume"


def object_load(obj: CatalogObject, rule: LoadRule, mesh: Any = None) -> ObjectLoad:
    """The load ``obj`` must be held against under ``rule``; ``mesh`` (its built mesh) is
    needed only when the load comes from its volume."""
    if rule.load is not None:
        return ObjectLoad(obj.name, rule.load, None, "fixed")
    if obj.mass is not None:
        mass, source = obj.mass, "catalog"
    else:
        if mesh is None:
            raise ValueError(f"object {obj.name!r}: its mesh is needed for its volume")
        volume, source = object_volume(mesh)
        mass = volume * rule.density
    return ObjectLoad(obj.name, mass * GRAVITY * rule.safety_factor, mass, source)


#: Columns of a coverage frame (``coverage`` table, :mod:`tipforge.app.store`).
COLUMNS = ("object", "pair", "tip_a", "tip_b", "load_n", "mass_kg", "mass_source",
           "least_break_n", "margin", "covered", "reason")


def coverage(plans: pd.DataFrame, stability: pd.DataFrame, loads: dict[str, ObjectLoad],
             *, directions: tuple[str, ...] = DIRECTIONS) -> pd.DataFrame:
    """One row per (object, pair) of ``plans`` whose object has a load: whether the pair
    covers it, its least break force over ``directions`` (N; default all six, the directions
    the realistic planner chooses by: in a top-down pick gravity pulls along the pointing,
    ±Y^F; ``stability.PAPER_DIRECTIONS`` for the paper's four), the margin (that force over
    the load; ≥ 1 where covered) and, where not covered, why."""
    pulled = stability[stability.direction.isin(directions)]
    forces = {key: g for key, g in pulled.groupby(["object", "pair"], sort=False)}
    rows = []
    for plan in plans.to_dict("records"):
        obj = str(plan["object"])
        if obj not in loads:
            continue
        load = loads[obj]
        least, reason = _least_break(plan, forces.get((obj, plan["pair"])), load.load,
                                     directions)
        margin = least / load.load if least is not None and load.load is not None else None
        rows.append({"object": obj, "pair": plan["pair"], "tip_a": plan["tip_a"],
                     "tip_b": plan["tip_b"], "load_n": load.load, "mass_kg": load.mass,
                     "mass_source": load.source, "least_break_n": least, "margin": margin,
                     "covered": reason == "", "reason": reason})
    return pd.DataFrame(rows, columns=list(COLUMNS))


def _least_break(plan: Mapping[Any, Any], forces: pd.DataFrame | None, load: float | None,
                 directions: tuple[str, ...]) -> tuple[float | None, str]:
    """(least break force over ``directions`` or None, why the plan (a ``plans`` row)
    does not cover its object: "" where it does)."""
    if plan["status"] != "ok" or not plan["feasible"]:
        note = f": {plan['message']}" if plan["message"] else ""
        return None, f"no grasp ({plan['status']}{note})"
    if plan["collision_free"] is False:
        return None, "the gripper's bodies collide with the object"
    # a plan made from a scan is executed on the true object where one is known
    if plan.get("truth_touched") is False:
        return None, "the fingers met nothing of the true object (planned on a scan)"
    if plan.get("truth_collision_free") is False:
        return None, "the gripper's bodies collide with the true object (planned on a scan)"
    if forces is None or not len(forces):
        return None, "no pull test recorded"
    if not bool(forces.equilibrium.iloc[0]):
        return None, "not held at rest (the stability model)"
    missing = sorted(set(directions) - set(forces.direction))
    if missing:
        return None, f"no pull test in {', '.join(missing)}"
    weakest = int(np.argmin(forces.break_force.to_numpy()))
    least = float(forces.break_force.iloc[weakest])
    if load is None:
        return least, "its load is unknown (see mass_source)"
    if not np.isfinite(least) or least < load:
        return least, (f"breaks at {least:.2f} N < {load:.2f} N in "
                       f"{forces.direction.iloc[weakest]}")
    return least, ""


def catalog_loads(objects: Any, rule: LoadRule) -> dict[str, ObjectLoad]:
    """Each catalog object's load under ``rule``, by name; a mesh is built only where the
    load comes from its volume."""
    from tipforge.perception import object_mesh

    out = {}
    for obj in objects:
        needs_mesh = rule.load is None and obj.mass is None
        try:
            out[obj.name] = object_load(obj, rule, object_mesh(obj) if needs_mesh else None)
        except TipforgeError as exc:  # a mesh that fails fails its plans too, which say why
            out[obj.name] = ObjectLoad(obj.name, None, None, f"no load: {exc}"[:200])
    return out


def check_evaluated(objects: Any, plans: pd.DataFrame, where: str) -> None:
    """Every object of ``objects`` has plans in ``plans`` (``where``: the run, for the
    message): a recommendation over objects never planned would call them uncovered."""
    planned = set(plans.object)
    missing = [o.name for o in objects if o.name not in planned]
    if missing:
        raise CoverageError(f"recommend: object {missing[0]!r} (and {len(missing) - 1} more) "
                            f"has no plans in {where}: evaluate the catalog first"
                            if len(missing) > 1 else
                            f"recommend: object {missing[0]!r} has no plans in {where}: "
                            f"evaluate the catalog first")


def coverage_rows(frame: pd.DataFrame) -> list[dict[str, Any]]:
    """``coverage`` rows of a frame, a missing number as None (a null, not NaN)."""
    return [{str(k): (None if isinstance(v, float) and math.isnan(v) else v)
             for k, v in r.items()}
            for r in frame.to_dict("records")]
