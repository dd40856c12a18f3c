"""tipforge: fingertip surface design on contact primitives and grasp planning on them.

An implementation of Song, Wang and Hang, "Fingertip Surface Optimization for Robust Grasping
on Contact Primitives", IEEE RA-L 2018. The core (this package) never imports Prefect; the
orchestration lives in the ``flows`` and ``tasks`` packages of the same distribution.

The public API, what a script uses (``from tipforge import plan, design, load_catalog``), is
the names in ``__all__``, grouped by the pipeline's steps:

- catalogs and objects: :func:`load_catalog`, :func:`shipped_catalog`, :class:`Catalog`,
  :class:`CatalogObject`, :func:`build_mesh`, :func:`build_shape`;
- contact areas and primitives (Sec. III-IV): :class:`TipShape`, :class:`ContactArea`,
  :func:`extract_area`, :func:`catalog_areas`, :func:`difference`, :func:`difference_matrix`,
  :func:`cluster`, :class:`Clustering`, :func:`elbow`, :class:`Elbow`;
- fingertips (Sec. V): :func:`design`, :func:`flat`, :func:`least_squares`, :class:`Design`,
  :func:`solid`, :func:`write_printables`, :class:`BaseSpec`;
- grasp planning (Sec. VI): :func:`plan`, :class:`PlannerParams`, :class:`GraspPlan`,
  :class:`Grasp`, :class:`GripperSpec`, :func:`load_gripper`;
- holding (Sec. VII): :func:`pull_test`, :class:`PullTest`, :class:`StabilityParams`,
  :class:`Robustness` (:func:`tipforge.robustness.robustness` computes one), the MuJoCo
  check :func:`simulate_pull` with :class:`PhysicsParams`;
- perception: :class:`ScanSpec`, :func:`simulate_scan`, :func:`perceive_scan`,
  :func:`perceive_cloud`;
- the fingertip set to print: :func:`recommend`, :class:`Recommendation`;
- :class:`TipforgeError`, the base of every bad-input error.

Each name is imported from its module on first use (PEP 562): ``import tipforge`` loads no
numerical library, and a task's cache key, which follows the imports a module's source makes
and reaches this ``__init__`` from every module, does not take in the whole core.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: Each public name and the module that defines it.
_PUBLIC = {
    **dict.fromkeys(("load_catalog", "shipped_catalog", "Catalog", "CatalogObject"),
                    "tipforge.catalog"),
    **dict.fromkeys(("build_mesh", "build_shape"), "tipforge.shapes"),
    **dict.fromkeys(("TipShape", "ContactArea", "extract_area", "difference",
                     "difference_matrix"), "tipforge.contact"),
    "catalog_areas": "tipforge.training",
    **dict.fromkeys(("cluster", "Clustering", "elbow", "Elbow"), "tipforge.clustering"),
    **dict.fromkeys(("design", "flat", "least_squares", "Design"), "tipforge.fingertip"),
    **dict.fromkeys(("solid", "write_printables", "BaseSpec"), "tipforge.printing"),
    "plan": "tipforge.grasp_planning",
    "PlannerParams": "tipforge.planner_params",
    **dict.fromkeys(("GraspPlan", "Grasp"), "tipforge.grasp"),
    **dict.fromkeys(("GripperSpec", "load_gripper"), "tipforge.gripper"),
    **dict.fromkeys(("pull_test", "PullTest", "StabilityParams"), "tipforge.stability"),
    "Robustness": "tipforge.robustness",
    **dict.fromkeys(("simulate_pull", "PhysicsParams"), "tipforge.physics"),
    **dict.fromkeys(("ScanSpec", "simulate_scan"), "tipforge.scans"),
    **dict.fromkeys(("perceive_scan", "perceive_cloud"), "tipforge.perception"),
    **dict.fromkeys(("recommend", "Recommendation"), "tipforge.recommendation"),
    "TipforgeError": "tipforge.errors",
}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str) -> object:
    # by name, not an import statement: the tasks' cache keys follow the imports a module's
    # source makes, and every module reaches this package's __init__
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'tipforge' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once imported, found without this hook
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_PUBLIC})
