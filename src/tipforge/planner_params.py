"""The planner's parameters (:class:`PlannerParams`): Algorithm 2's ``iter``, ``κ``, ``L``, eq. 11's
opening range and ``ε``, and the realistic mode's gripper, crossings, friction cone, centres and
widening, each default with where its value comes from."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from tipforge.defaults import MAX_PLANNER_ITERATIONS, MIN_AREA_POINTS, MU, SAMPLING_DENSITY
from tipforge.errors import TipforgeError
from tipforge.fingertip import DEFAULT_RESOLUTION
from tipforge.gripper import GripperSpec

CENTRE_MODES = ("centroid", "spread")
#: Most widening rounds (PlannerParams.widen): there are two kinds of round.
MAX_WIDEN = 2
CROSSINGS = ("outermost", "solid")
ANTIPODAL = ("epsilon", "friction")


class PlannerError(TipforgeError):
    """Bad input to the planner."""


@dataclass(frozen=True)
class PlannerParams:
    """Parameters of the planner; the paper gives no numbers, so each default says why.

    iterations
        ``iter``: samples per range per level. 16 gives 12° steps on level 1 over α and β
        (a 20 mm pad on a 5 cm object spans ~20°) and 22.5° steps in t.
    kappa
        Range reduction per level (``κ ∈ N``): 2 halves the ranges, so level l's range still
        covers two of level l-1's steps around the best.
    levels
        ``L``: 3 levels reach 3° steps in α, β, finer than a pad's tolerance to misplacement.
    gripper
        The gripper (:class:`tipforge.gripper.GripperSpec`, default Baxter's electric gripper):
        its opening limits and bodies. None: no body, and eq. 11's ``omega1``, ``omega2`` bound
        ``|c1 - c2|`` (the paper's mode).
    omega1, omega2
        Eq. 11's opening range without a gripper: 5 mm (the closed fingers' pads must not
        touch) to 100 mm (the 0-10 cm opening of Baxter's electric parallel gripper).
    crossings
        ``"solid"`` (default): every pair of line crossings that bounds solid material;
        ``"outermost"``: the two outermost intersections (Algorithm 2).
    antipodal, epsilon, mu
        ``"friction"`` (default): the grasp axis inside both friction cones of ``mu``
        (``defaults.MU``, the stability model's friction too); ``"epsilon"``: eq. 11's
        ``|n1 + n2| ≤ ε``, ε = 0.25 (normals within ~14° of opposition, ``2 sin(θ/2) = ε``).
    centre_mode, centres, refine_centres, centre_radius
        ``"spread"`` (default): ``centres`` = 8 candidate centres, the centre of mass and the
        rest spread over the object's medial structure (midpoints of inward rays from surface
        points, farthest-point sampled); each is ranked by a coarse first level (``iter / 2``
        samples per range) and the best ``refine_centres`` = 2 get the full search.
        ``"centroid"``: ``centres`` sampled uniformly within ``centre_radius`` = 5 mm of the
        point cloud's centroid ("a small range around the geometric center"), one in the paper.
    com_weight
        Weight (m² of γ per m² of distance) of the squared distance from the centre of mass to
        the grasp axis in the objective: 1.6e-3 makes an axis 25 mm from the centre of mass
        cost as much as 1 mm² of eq. 12 (an RMS height error of 0.7 mm per finger), so a good
        match is not traded for a few millimetres, and among equal matches the grasp nearest
        the centre of mass wins (gravity's torque about the contacts grows with the distance).
    density
        Samples per m² of the object's point cloud (``defaults.SAMPLING_DENSITY``).
    normal_radius
        Contact normals average the sampled normals within 3 mm of the hit: wide enough to give
        the bisector on an edge, small against the 10 mm half-pad so faces keep their normal.
    resolution
        Discretisation of each fingertip surface (the fingertip module's default, 64 × 64).
    top_k, distinct_distance
        Distinct best grasps returned besides the best: their contacts differ by at least 10 mm.
    min_points
        Fewest points per contact area (``defaults.MIN_AREA_POINTS``); sparser candidates are
        skipped.
    widen
        Rounds of widening when level 1 finds no grasp the gripper can execute from any centre
        (a thin wall or a rim reached only through a narrow window of approach directions):
        round 1 searches the same centres with twice the pointings t (a rim's or a wall's
        narrow window of approach directions), round 2 adds ``centres`` further medial centres
        and a grid of lines twice as fine (``2 (iter - 1) + 1`` samples per range: every earlier
        line and those between). 2 by default; past it the plan is
        infeasible and says that the budget was spent (``GraspPlan.note``). The paper's mode
        has none (Algorithm 2 stops after its levels).
    """

    iterations: int = 16
    kappa: float = 2.0
    levels: int = 3
    gripper: GripperSpec | None = field(default_factory=GripperSpec)
    omega1: float = 0.005
    omega2: float = 0.100
    crossings: str = "solid"
    antipodal: str = "friction"
    epsilon: float = 0.25
    mu: float = MU
    centre_mode: str = "spread"
    centres: int = 8
    refine_centres: int = 2
    centre_radius: float = 0.005
    com_weight: float = 1.6e-3
    density: float = SAMPLING_DENSITY
    normal_radius: float = 0.003
    resolution: tuple[int, int] = DEFAULT_RESOLUTION
    top_k: int = 5
    distinct_distance: float = 0.010
    min_points: int = MIN_AREA_POINTS
    widen: int = 2

    @classmethod
    def paper(cls, **overrides: Any) -> PlannerParams:
        """Algorithm 2 to the letter: one centre near the centroid, the outermost intersections,
        eq. 11 and no gripper (Fig 10/11)."""
        values: dict[str, Any] = {"gripper": None, "crossings": "outermost",
                                  "antipodal": "epsilon", "centre_mode": "centroid",
                                  "centres": 1, "com_weight": 0.0, "widen": 0}
        return cls(**{**values, **overrides})

    @property
    def mode(self) -> str:
        """"paper" when every setting is Algorithm 2's (:meth:`paper`), else "realistic"."""
        paper = (self.gripper is None and self.crossings == "outermost"
                 and self.antipodal == "epsilon" and self.centre_mode == "centroid"
                 and self.com_weight == 0 and self.widen == 0)
        return "paper" if paper else "realistic"

    def __post_init__(self) -> None:
        if int(self.iterations) != self.iterations or not (
                2 <= self.iterations <= MAX_PLANNER_ITERATIONS):
            raise PlannerError(f"Expected iterations (iter) ≥ 2 and ≤ {MAX_PLANNER_ITERATIONS} "
                               f"(defaults.MAX_PLANNER_ITERATIONS: the work grows as iter³), "
                               f"got {self.iterations!r}")
        if not self.kappa >= 1:
            raise PlannerError(f"Expected kappa (κ) ≥ 1, got {self.kappa!r}")
        if int(self.levels) != self.levels or self.levels < 1:
            raise PlannerError(f"Expected levels (L) ≥ 1, got {self.levels!r}")
        if not 0 <= self.omega1 <= self.omega2:
            raise PlannerError(f"Expected 0 ≤ omega1 (Ω1) ≤ omega2 (Ω2), got Ω1 = "
                               f"{self.omega1!r}, Ω2 = {self.omega2!r}")
        if not self.epsilon >= 0:
            raise PlannerError(f"Expected epsilon (ε) ≥ 0, got {self.epsilon!r}")
        if not (np.isfinite(self.mu) and self.mu >= 0):
            raise PlannerError(f"Expected mu (μ) ≥ 0, got {self.mu!r}")
        for name, allowed in (("crossings", CROSSINGS), ("antipodal", ANTIPODAL),
                              ("centre_mode", CENTRE_MODES)):
            if getattr(self, name) not in allowed:
                raise PlannerError(f"Expected {name} in {', '.join(map(repr, allowed))}, got "
                                   f"{getattr(self, name)!r}")
        for name in ("centres", "refine_centres"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise PlannerError(f"Expected {name} ≥ 1, got {v!r}")
        if int(self.widen) != self.widen or not 0 <= self.widen <= MAX_WIDEN:
            raise PlannerError(f"Expected widen in 0..{MAX_WIDEN} rounds, got {self.widen!r}")
        for name in ("centre_radius", "normal_radius", "distinct_distance", "com_weight"):
            if not getattr(self, name) >= 0:
                raise PlannerError(f"Expected {name} ≥ 0, got {getattr(self, name)!r}")
        if not self.density > 0:
            raise PlannerError(f"Expected density > 0, got {self.density!r}")
        if self.gripper is not None and not isinstance(self.gripper, GripperSpec):
            raise PlannerError(f"Expected gripper to be a GripperSpec or None, got "
                               f"{type(self.gripper).__name__}")

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "mode": self.mode}

