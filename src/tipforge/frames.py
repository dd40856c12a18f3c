"""Contact frames (docs/design.md conventions) and rigid transforms.

A contact frame is a rotation ``R`` whose columns are ``X^F, Y^F, Z^F``:

- ``Z^F`` is the fingertip's normal, pointing from the fingertip into the object. On a parallel
  gripper it is the finger's closing direction (:func:`finger_frames`: from this contact
  towards the other; the two pads face each other and never turn to meet the surface); for an
  example contact of a training grasp it is minus the contact's outward normal, which is the
  closing axis of an antipodal grasp;
- ``Y^F`` is the finger pointing direction ``t`` made orthogonal to ``Z^F``;
- ``X^F = Y^F × Z^F`` (so ``det R = +1``, right-handed).

A point goes into the frame by ``R.T @ (p - c)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from tipforge.checks import FloatArray, check_points, check_vector
from tipforge.defaults import PARALLEL_TOL
from tipforge.errors import GeometryError


def contact_frame(normal: ArrayLike, pointing: ArrayLike) -> FloatArray:
    """Contact frame whose ``Z^F`` is minus ``normal``, with pointing direction ``t``.

    Parameters
    ----------
    normal : (3,) float
        The direction out of the object that the pad faces against (any non-zero length): an
        example contact's outward surface normal, or a finger's closing axis reversed
        (:func:`finger_frames`).
    pointing : (3,) float
        The finger pointing direction ``t``; must not be parallel to ``normal``.

    Returns
    -------
    R : (3, 3) float
        Columns ``X^F, Y^F, Z^F``; orthonormal, ``det R = 1``, ``Z^F = -normal/|normal|``.
    """
    n = check_vector(normal, "normal")
    t = check_vector(pointing, "pointing")
    frames = contact_frames(n[None, :], t[None, :])
    return frames[0]


def finger_frames(c1: ArrayLike, c2: ArrayLike, pointing: ArrayLike
                  ) -> tuple[FloatArray, FloatArray]:
    """The two fingertips' frames of a parallel-gripper grasp on contacts ``c1``, ``c2``.

    Both fingers close along one axis and each pad is fixed to its finger (the paper's eq. 1:
    ``Z^F`` is the fingertip's normal): ``Z^F`` of the finger on ``c1`` is the closing axis
    from ``c1`` towards ``c2``, the other finger's its opposite; ``Y^F`` is the shared pointing
    made orthogonal to it. The object's surface normals at the contacts play no part: where
    they differ from the axis, the object turns or shifts between the pads, the pads do not.

    Parameters
    ----------
    c1, c2 : (3,) float
        The contacts (distinct).
    pointing : (3,) float
        The shared pointing direction ``t``; must not be parallel to ``c1 - c2``.

    Returns
    -------
    R1, R2 : (3, 3) float
        Columns ``X^F, Y^F, Z^F`` of each finger; ``Z^F`` of R2 is minus that of R1, and so is
        its ``X^F``.
    """
    a = check_vector(c1, "c1", nonzero=False)
    b = check_vector(c2, "c2", nonzero=False)
    if not np.linalg.norm(a - b) > 0:
        raise GeometryError(f"Expected two distinct contacts, got {a.tolist()} twice")
    frames = contact_frames(np.stack([a - b, b - a]), np.stack([pointing, pointing]))
    return frames[0], frames[1]


def closing_directions(c1: ArrayLike, c2: ArrayLike) -> FloatArray:
    """(2p, 3) float: for p grasps' contacts ``c1``, ``c2`` (p, 3) each, the directions whose
    :func:`contact_frames` are the fingers' frames (:func:`finger_frames`), interleaved: row
    ``2i`` is ``c1[i] - c2[i]`` (out of the object at ``c1``, away from the other finger), row
    ``2i + 1`` its opposite."""
    a = np.asarray(c1, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(c2, dtype=np.float64).reshape(-1, 3)
    out = np.empty((2 * len(a), 3))
    out[0::2], out[1::2] = a - b, b - a
    return out


def contact_frames(normals: ArrayLike, pointings: ArrayLike) -> FloatArray:
    """Vectorised :func:`contact_frame`: (n, 3) normals and pointings to (n, 3, 3) frames."""
    n = check_points(normals, "normals")
    t = check_points(pointings, "pointings")
    if n.shape != t.shape:
        raise GeometryError(
            f"Expected normals and pointings of the same shape, got {n.shape} and {t.shape}"
        )
    n_len = np.linalg.norm(n, axis=1)
    t_len = np.linalg.norm(t, axis=1)
    for name, length, arr in (("normal", n_len, n), ("pointing", t_len, t)):
        if np.any(length == 0.0):
            bad = int(np.flatnonzero(length == 0.0)[0])
            raise GeometryError(f"Expected a non-zero {name}, got {arr[bad].tolist()}")
    z = -n / n_len[:, None]
    y = t - np.sum(t * z, axis=1)[:, None] * z
    y_len = np.linalg.norm(y, axis=1)
    parallel = y_len <= PARALLEL_TOL * t_len
    if np.any(parallel):
        bad = int(np.flatnonzero(parallel)[0])
        raise GeometryError(
            f"Expected a pointing direction not parallel to the normal, got pointing "
            f"{t[bad].tolist()} and normal {n[bad].tolist()}"
        )
    y = y / y_len[:, None]
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=2)


def to_frame(points: ArrayLike, center: ArrayLike, frame: ArrayLike) -> FloatArray:
    """Express world ``points`` (n, 3) in the frame ``(center, frame)``: ``R.T @ (p - c)``."""
    p = check_points(points)
    c = check_vector(center, "center", nonzero=False)
    r = np.asarray(frame, dtype=np.float64)
    if r.shape != (3, 3):
        raise GeometryError(f"Expected frame with shape (3, 3), got {r.shape}")
    return (p - c) @ r


def from_frame(points: ArrayLike, center: ArrayLike, frame: ArrayLike) -> FloatArray:
    """Inverse of :func:`to_frame`: frame coordinates (n, 3) back to world, ``c + R @ q``."""
    q = check_points(points)
    c = check_vector(center, "center", nonzero=False)
    r = np.asarray(frame, dtype=np.float64)
    return q @ r.T + c


def rotation_about(axis: ArrayLike, angle: float) -> FloatArray:
    """Rotation matrix (3, 3) of ``angle`` radians about ``axis`` (Rodrigues' formula)."""
    a = check_vector(axis, "axis")
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def random_rotation(rng: np.random.Generator | int | None = None) -> FloatArray:
    """A uniformly distributed rotation (3, 3) from a normalised Gaussian quaternion."""
    g = np.random.default_rng(rng)
    q = g.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_vectors(vectors: ArrayLike) -> FloatArray:
    """Rotations (n, 3, 3) of rotation vectors (n, 3) (axis times angle, radians; Rodrigues'
    formula, exact at zero)."""
    v = np.asarray(vectors, dtype=np.float64).reshape(-1, 3)
    angle = np.linalg.norm(v, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = np.where(angle[:, None] > 0, v / angle[:, None], 0.0)
    k = np.zeros((len(v), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = axis[:, 2], -axis[:, 1], axis[:, 0]
    s, c = np.sin(angle)[:, None, None], (1.0 - np.cos(angle))[:, None, None]
    return np.eye(3)[None] + s * k + c * np.matmul(k, k)
