"""The pads' friction at the rest pose: what the elastic stick keeps of the way there.

The model's stick is path-independent (its stretch from where the pads closed, capped at
``μ N``: :mod:`tipforge.pads`), exact for a monotone pull. Between parallel pads an object often
turns or shifts into its rest pose (a box on a tilted line turns flush, a cylinder slides into a
groove), and the elements that slid on the way would keep the whole motion as stretch: a box
turned flush then broke at 3.5 N along the closing axis instead of 2 F. :func:`relax_friction`
applies elastic-plastic friction's return mapping once, at rest.
"""

from __future__ import annotations

import numpy as np

from tipforge.equilibrium import Holds, Settling, retraction
from tipforge.frames import rotation_vectors


def relax_friction(hs: Holds, rests: list[Settling]) -> Holds:
    """The grasps with their friction's memory of the way to rest: an element whose stick
    stretched past what its friction carries at the rest pose (``|stick| > μ N``) slipped on
    the way there, so its anchor follows the object until the stretch is ``μ N / k_t`` (the
    return mapping of elastic-plastic friction, done once, at rest). The rest's forces, and so
    its equilibrium, are unchanged (a slipping element already pulled with ``μ N``); the pulls
    then start from what a pad that let the object settle under it holds, not from the
    anchors where the pads first closed (an object that turned or shifted into its rest pose,
    between parallel pads, kept its whole settling motion as stretch otherwise). Grasps
    without a rest pose keep their anchors."""
    anchors = hs.anchors.copy()
    for g, (h, rest) in enumerate(zip(hs.holds, rests, strict=True)):
        if not rest.equilibrium:
            continue
        grip, x = h.grip, rest.x[None]
        rot = rotation_vectors(x[:, 3:] / h.length)
        m = grip.meet(rot, x[:, :3], h.com)
        r, _ = retraction(h, m)
        _, normal_force, _ = grip.forces(m, r, h.mu)
        stretch = np.sqrt(np.sum(m.slip * m.slip, axis=-1))                  # (1, 2, E)
        cap = h.mu * normal_force / (grip.kt * grip.area)[None]
        keep = np.where(stretch > cap, cap / np.maximum(stretch, 1e-300), 1.0)
        f = grip.frames
        q_rot = np.matmul(np.matmul(f.transpose(0, 2, 1)[None], rot[:, None]), f[None])
        # the anchor A maps to Q A + t: moving the stretch back by (1 - keep) s moves A by
        # (1 - keep) Q^T s
        back = np.matmul(((1.0 - keep)[..., None] * m.slip), q_rot)[0]           # (2, E, 3)
        anchors[g] = grip.anchors - back
    return hs.with_anchors(anchors)
