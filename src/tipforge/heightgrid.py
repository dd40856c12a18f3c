"""Nearest points of a surface sampled on a regular x-y grid (a fingertip's discretised Bézier
surface, eq. 9: its control points keep the regular x-y grid, so its samples do), exactly.

Eq. 3 pairs every point of a contact area with its nearest point of the fingertip's
discretisation, and the planner asks it of millions of points a plan. A KD-tree answers in
general; here the target is a height field on a regular grid, and a branch and bound over
blocks of that grid is several times faster: each block of ``BLOCK × BLOCK`` samples keeps the
box of its x, y and z; a query scans first the block under it, then only the blocks whose box
lies nearer than the best point found (a lower bound of every distance in them). The answer is
the nearest point itself, not an approximation: ties between equally near points (a flat patch)
may pick another of them than a KD-tree does, with the same distance.
tests/test_contact.py holds it equal to SciPy's cKDTree; bench/planner.py times both.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tipforge.checks import FloatArray

#: Samples per side of a block: 8 × 8 on a 64 × 64 fingertip grid (64 blocks): a query scans
#: its own block and the few whose box is nearer than its best point.
BLOCK = 8
#: Largest deviation (relative to the grid's extent) of a sample's x from its column's, or y
#: from its row's, for the samples to count as a regular grid (a Bézier surface's sums round
#: to about 1e-16).
GRID_RTOL = 1e-9


def grid_shape(points: FloatArray) -> tuple[int, int] | None:
    """(rows, columns) when ``points`` (n, 3) are a grid in row-major order whose x is constant
    down each column and y constant along each row (:func:`tipforge.bezier.discretise`), else
    None."""
    n = len(points)
    for rows in range(2, int(np.sqrt(n)) + 2):
        if n % rows:
            continue
        cols = n // rows
        g = points.reshape(rows, cols, 3)
        scale = float(np.ptp(points[:, :2])) or 1.0
        if (np.max(np.abs(g[:, :, 0] - g[:1, :, 0])) <= GRID_RTOL * scale
                and np.max(np.abs(g[:, :, 1] - g[:, :1, 1])) <= GRID_RTOL * scale):
            return rows, cols
    return None


class HeightGrid:
    """A grid of samples prepared for nearest-point queries: the samples (rows, cols, 3) and
    each block's bounding box."""

    def __init__(self, points: FloatArray, shape: tuple[int, int]) -> None:
        rows, cols = shape
        self.grid = np.ascontiguousarray(points.reshape(rows, cols, 3), dtype=np.float64)
        br, bc = -(-rows // BLOCK), -(-cols // BLOCK)
        boxes = np.empty((br, bc, 6))
        for i in range(br):
            for j in range(bc):
                b = self.grid[i * BLOCK:(i + 1) * BLOCK, j * BLOCK:(j + 1) * BLOCK].reshape(-1, 3)
                boxes[i, j, 0::2] = b.min(axis=0)
                boxes[i, j, 1::2] = b.max(axis=0)
        self.boxes = boxes

    def nearest_z(self, queries: FloatArray) -> FloatArray:
        """(n,) the z of each query point's nearest sample (3-D distance)."""
        q = np.ascontiguousarray(queries, dtype=np.float64)
        return _nearest_z(q, self.grid, self.boxes, BLOCK)


@njit(cache=True, nogil=True)
def _nearest_z(q: FloatArray, grid: FloatArray, boxes: FloatArray,
               block: int) -> FloatArray:  # pragma: no cover - compiled
    rows, cols = grid.shape[0], grid.shape[1]
    br, bc = boxes.shape[0], boxes.shape[1]
    x0, x1 = grid[0, 0, 0], grid[0, cols - 1, 0]
    y0, y1 = grid[0, 0, 1], grid[rows - 1, 0, 1]
    out = np.empty(len(q))
    for k in range(len(q)):
        x, y, z = q[k, 0], q[k, 1], q[k, 2]
        # the block under the query first: a good best point to prune the others with
        fj = (x - x0) / (x1 - x0) * (cols - 1) if x1 != x0 else 0.0
        fi = (y - y0) / (y1 - y0) * (rows - 1) if y1 != y0 else 0.0
        bi = min(max(int(fi) // block, 0), br - 1)
        bj = min(max(int(fj) // block, 0), bc - 1)
        best, best_z = np.inf, 0.0
        best, best_z = _scan(grid, bi, bj, block, x, y, z, best, best_z)
        for i in range(br):
            for j in range(bc):
                if i == bi and j == bj:
                    continue
                dx = max(0.0, boxes[i, j, 0] - x, x - boxes[i, j, 1])
                dy = max(0.0, boxes[i, j, 2] - y, y - boxes[i, j, 3])
                dz = max(0.0, boxes[i, j, 4] - z, z - boxes[i, j, 5])
                if dx * dx + dy * dy + dz * dz < best:
                    best, best_z = _scan(grid, i, j, block, x, y, z, best, best_z)
        out[k] = best_z
    return out


@njit(cache=True, inline="always")
def _scan(grid: FloatArray, bi: int, bj: int, block: int, x: float, y: float, z: float,
          best: float, best_z: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """The nearest of a block's samples, if nearer than ``best`` (squared distance)."""
    rows, cols = grid.shape[0], grid.shape[1]
    for i in range(bi * block, min((bi + 1) * block, rows)):
        for j in range(bj * block, min((bj + 1) * block, cols)):
            dx, dy, dz = grid[i, j, 0] - x, grid[i, j, 1] - y, grid[i, j, 2] - z
            d = dx * dx + dy * dy + dz * dz
            if d < best:
                best, best_z = d, grid[i, j, 2]
    return best, best_z
