"""Input checkers in the style of pytransform3d: each returns the validated array.

Messages say what was expected and what arrived, e.g.
``Expected points with shape (n, 3), got (4, 2)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tipforge.defaults import TIP_SIZE_RANGE
from tipforge.errors import GeometryError

FloatArray = NDArray[np.float64]


def check_points(points: ArrayLike, name: str = "points", allow_empty: bool = True) -> FloatArray:
    """Return ``points`` as a finite (n, 3) float64 array, or raise ``GeometryError``."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise GeometryError(f"Expected {name} with shape (n, 3), got {arr.shape}")
    if not allow_empty and len(arr) == 0:
        raise GeometryError(f"Expected non-empty {name}, got 0 points")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])
        raise GeometryError(f"Expected finite {name}, got {arr[bad].tolist()} at row {bad}")
    return arr


def check_vector(vector: ArrayLike, name: str = "vector", nonzero: bool = True) -> FloatArray:
    """Return ``vector`` as a finite (3,) float64 array (non-zero unless told otherwise)."""
    arr = np.asarray(vector, dtype=np.float64)
    if arr.shape != (3,):
        raise GeometryError(f"Expected {name} with shape (3,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise GeometryError(f"Expected finite {name}, got {arr.tolist()}")
    if nonzero and not np.any(arr):
        raise GeometryError(f"Expected a non-zero {name}, got {arr.tolist()}")
    return arr


def check_positive(value: float, name: str) -> float:
    """Return ``value`` as a finite float > 0."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise GeometryError(f"Expected a number for {name}, got {value!r}") from exc
    if not np.isfinite(v) or v <= 0.0:
        raise GeometryError(f"Expected a finite {name} > 0, got {value!r}")
    return v


def unit(vector: ArrayLike, name: str = "vector") -> FloatArray:
    """Return ``vector`` normalised to length 1 (finite, non-zero)."""
    arr = check_vector(vector, name)
    return arr / np.linalg.norm(arr)


def check_seed(seed: object, name: str = "seed") -> int:
    """Return ``seed`` as a seed for numpy's generators: an integer ≥ 0."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise GeometryError(f"Expected {name} to be an integer ≥ 0, got {seed!r}")
    return int(seed)


def tip_side_problem(side: float) -> str:
    """"" for a side of the fingertip box within ``defaults.TIP_SIZE_RANGE`` (m), else what
    was expected, with a units hint where the value reads as millimetres."""
    low, high = TIP_SIZE_RANGE
    if low <= side <= high:
        return ""
    hint = (f"; metres, not millimetres: {side:g} mm is {side / 1000:g} m"
            if low <= side / 1000 <= high else "")
    return f"from {low:g} to {high:g} m (defaults.TIP_SIZE_RANGE){hint}"
