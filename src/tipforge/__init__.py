"""tipforge: fingertip surface design on contact primitives and grasp planning on them.

An implementation of Song, Wang and Hang, "Fingertip Surface Optimization for Robust Grasping
on Contact Primitives", IEEE RA-L 2018. The core (this package) never imports Prefect; the
orchestration lives in the ``flows`` and ``tasks`` packages of the same distribution.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

__all__ = ["plan"]


def __getattr__(name: str) -> object:
    # ``tipforge.plan`` without importing the numerical core on ``import tipforge`` (the
    # command line's start-up and the architecture tests import the package alone)
    if name == "plan":
        # by name, not an import statement: the tasks' cache keys follow the imports a
        # module's source makes, and every module reaches this package's __init__
        return importlib.import_module("tipforge.grasp_planning").plan
    raise AttributeError(f"module 'tipforge' has no attribute {name!r}")
