"""tipforge: fingertip surface design on contact primitives and grasp planning on them.

An implementation of Song, Wang and Hang, "Fingertip Surface Optimization for Robust Grasping
on Contact Primitives", IEEE RA-L 2018. The core (this package) never imports Prefect; the
orchestration lives in the ``flows`` and ``tasks`` packages of the same distribution.
"""

from __future__ import annotations

__version__ = "0.1.0"
