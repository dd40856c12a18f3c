"""The sweep of a level's contact areas over its pointings, compiled: for every contact and
pointing, which of the contact's neighbours lie in the pad's box, how many, and (screening) the
sum of their squared z-differences to each fingertip's height table
(:func:`tipforge.candidate_areas.extract_areas`, whose numpy loop is the reference: the same
arithmetic, equal to rounding, tests/test_planner.py). A level of a 16 k-face scan sweeps some
300 000 stored points over 16 pointings; numpy passes over them a dozen times per pointing, this
once.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tipforge.checks import FloatArray


@njit(cache=True, nogil=True)
def sweep(x0: FloatArray, y0: FloatArray, z: FloatArray, sizes: np.ndarray, a: FloatArray,
          b: FloatArray, valid: np.ndarray, half: FloatArray, levels: FloatArray,
          flat: np.ndarray, heights: FloatArray, table_half: FloatArray, voxel: float
          ) -> tuple[np.ndarray, np.ndarray, FloatArray]:  # pragma: no cover - compiled
    """inside (T, N) bool, counts (m, T) int and screening sums (K, m, T) of the stored points
    (x0, y0, z) (N,) of ``m`` contacts (``sizes`` points each, in order) turned into the frames
    of T pointings (``a``, ``b``, ``valid`` (m, T): x = b x0 - a y0, y = a x0 + b y0). Target k
    screens with its ``levels[k]`` where ``flat[k]``, else with its table ``heights[k]``
    (voxels of edge ``voxel`` over ``|.| ≤ table_half``, clamped, as HeightTable.flat_index)."""
    m, t = a.shape
    n = len(x0)
    k_count = len(levels)
    inside = np.zeros((t, n), dtype=np.bool_)
    counts = np.zeros((m, t), dtype=np.int64)
    sums = np.zeros((k_count, m, t))
    nx, ny, nz = heights.shape[1], heights.shape[2], heights.shape[3]
    inv = 1.0 / voxel
    start = 0
    for j in range(m):
        stop = start + sizes[j]
        for q in range(t):
            if not valid[j, q]:
                continue
            aq, bq = a[j, q], b[j, q]
            c = 0
            for i in range(start, stop):
                x = bq * x0[i] - aq * y0[i]
                y = aq * x0[i] + bq * y0[i]
                if abs(x) > half[0] or abs(y) > half[1]:
                    continue
                inside[q, i] = True
                c += 1
                if k_count == 0:
                    continue
                ix = min(max(int((x + table_half[0]) * inv), 0), nx - 1)
                iy = min(max(int((y + table_half[1]) * inv), 0), ny - 1)
                iz = min(max(int((z[i] + table_half[2]) * inv), 0), nz - 1)
                for k in range(k_count):
                    zn = levels[k] if flat[k] else heights[k, ix, iy, iz]
                    sums[k, j, q] += (z[i] - zn) ** 2
            counts[j, q] = c
        start = stop
    return inside, counts, sums
