"""The public API of :mod:`tipforge`: each name and the module that defines it.

The names, grouped by the pipeline's steps:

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

This map lives apart from the package's ``__init__``, which loads it by name: a task's
cache key takes in the source of every module an import statement reaches, and every module
reaches ``tipforge/__init__.py``, so a name added here re-keys nothing.
"""

from __future__ import annotations

#: Each public name and the module that defines it.
PUBLIC = {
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
