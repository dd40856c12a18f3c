"""Grasp centres: Algorithm 2's centre near the point cloud's centroid, and the realistic mode's
centres spread over the object's medial structure, ranked by a coarse first level."""

from __future__ import annotations

import numpy as np

from tipforge.candidates import axis_distance
from tipforge.checks import FloatArray
from tipforge.grasp import Centre
from tipforge.matching import screened_best
from tipforge.perception import OBSERVED_SPACINGS
from tipforge.plan_scene import Collisions, Scene, cast_level, level_grid, new_counts
from tipforge.planner_params import PlannerParams
from tipforge.sampling import PointCloud


def centroid_centres(cloud: PointCloud, params: PlannerParams, frame: FloatArray,
                     rng: np.random.Generator) -> FloatArray:
    """Centres uniform in a ball of ``centre_radius`` around the cloud's centroid; the offsets
    are drawn in the search frame, so a rigid motion of the scene moves them rigidly."""
    direction = rng.normal(size=(params.centres, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    radius = params.centre_radius * rng.random(params.centres) ** (1 / 3)
    return cloud.points.mean(axis=0) + (direction * radius[:, None]) @ frame.T


#: Surface points whose inward rays propose medial centres (the midpoints of their chords).
MEDIAL_PROPOSALS = 256


def chord_frame(direction: FloatArray, reference: FloatArray) -> FloatArray:
    """A rotation whose first axis is ``direction``, completed from the axes of ``reference``
    (its z, or its y where z is nearly parallel), so a rigid motion of the scene turns it
    rigidly."""
    x = direction / np.linalg.norm(direction)
    helper = reference[:, 2] if abs(float(x @ reference[:, 2])) < 0.9 else reference[:, 1]
    z = helper - (helper @ x) * x
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


def medial_centres(scene: Scene, count: int, rng: np.random.Generator,
                   chosen: list[Centre] | None = None) -> list[Centre]:
    """``count`` grasp centres spread through the object: its centre of mass (in the search
    frame), then points of its medial structure, each the midpoint of the chord from a surface
    point along its inward normal to the next crossing (inside a wall, in a tube's core), chosen
    by farthest-point sampling so they cover the object's parts rather than cluster. A medial
    centre's lines are swept around its chord (``d(0, 0)``), where the material is antipodal
    across a wall. With ``chosen`` (centres already searched), ``count`` further centres
    farthest from them."""
    # on a perceived object, from the observed points only: the unseen surface's samples are
    # the outermost the object may be, and a centre in the space hidden beneath it is no centre
    cloud = scene.cloud if scene.observed is None else scene.observed.cloud
    pick = rng.choice(len(cloud), size=min(MEDIAL_PROPOSALS, len(cloud)), replace=False)
    pts, nrm = cloud.points[pick], cloud.normals[pick]
    inward = -nrm
    # a mesh's samples lie on its surface: a micrometre inwards passes it; observed points lie
    # within their spacing of a perceived solid's surface, on either side
    start = 1e-6 if scene.observed is None else scene.observed.spacing / OBSERVED_SPACINGS
    face, hit, _ = scene.rays.first_hits(pts + start * inward, inward)
    ok = face >= 0
    # a chord longer than the widest opening crosses material no gripper closes on along it
    # (a rim seen from its top runs down the whole wall)
    ok[ok] &= np.linalg.norm(hit[ok] - pts[ok], axis=1) <= widest_opening(scene)
    if scene.observed is not None:  # a chord that ends where nothing was seen has no grasp
        ok[ok] &= scene.observed.tree.query(hit[ok])[0] <= scene.observed.spacing
    proposals, chords = 0.5 * (pts[ok] + hit[ok]), inward[ok]
    before = list(chosen or [Centre(point=scene.com, frame=scene.frame)])
    out = [] if chosen else list(before)
    if len(proposals):
        nearest = np.min(np.linalg.norm(proposals[:, None, :]
                                        - np.array([c.point for c in before])[None], axis=2),
                         axis=1)
        while len(out) < count:
            j = int(np.argmax(nearest))
            if nearest[j] <= 0:
                break
            out.append(Centre(point=proposals[j], frame=chord_frame(chords[j], scene.frame)))
            nearest = np.minimum(nearest, np.linalg.norm(proposals - proposals[j], axis=1))
    return out


def widest_opening(scene: Scene) -> float:
    """The largest distance between contacts the gripper can close on (m)."""
    p = scene.params
    if p.gripper is None:
        return float(p.omega2)
    g = p.gripper
    return float(g.opening_limits()[1] - sum(scene.standoffs) - 2 * g.base.base_thickness)


def ranked_centres(scene: Scene, centres: list[Centre]) -> list[Centre]:
    """Every centre ranked by its coarse first level (``iter / 2`` samples per range), on the
    screening measure alone (:func:`tipforge.matching.screened_best`, for every method, so all
    methods search the same centres): by the best screened objective of a candidate the
    gripper's check accepts, then, among centres with none, by how many contact pairs passed
    the feasibility tests (a finer grid may find a grasp the check accepts there)."""
    p = scene.params
    coarse = max(2, int(np.ceil(p.iterations / 2)))
    score, pairs = [], []
    for centre in centres:
        counts = new_counts()
        level, _ = cast_level(scene, centre, *level_grid(p, (0.0, 0.0, 0.0), 0, coarse))
        penalty = p.com_weight * axis_distance(level.pairs, scene.com) ** 2
        checker = Collisions(scene, level) if p.gripper is not None else None
        score.append(screened_best(scene.matching, level, penalty,
                                   None if checker is None else checker.free, counts))
        pairs.append(len(level.pairs))
    order = np.lexsort((-np.asarray(pairs), np.asarray(score)))
    return [centres[i] for i in order]


