"""What the planner answers: a candidate :class:`Grasp` (its contacts, pointing, eq. 12's cost and
the gripper's verdict), the :class:`GraspPlan` of one object and fingertip pair, and a grasp
:class:`Centre` with the frame its lines refer to."""

from __future__ import annotations

from dataclasses import dataclass

from tipforge.checks import FloatArray
from tipforge.contact import TipShape


@dataclass(frozen=True)
class Grasp:
    """One candidate grasp.

    ``cost`` is eq. 12 (m², both fingers' γ); ``objective`` adds the centre-of-mass term;
    ``swapped`` means tip a is on c2; ``gamma_a``/``gamma_b`` each tip's γ at its contact.
    ``com_distance`` is the distance (m) from the object's centre of mass to the grasp axis.
    ``opening`` is what the gripper opens to: the gap between its finger blades with a gripper,
    ``|c1 - c2|`` without; ``opening_margin`` how far it stays inside the limits (m).
    ``standoff1``/``standoff2``: distance from each contact to the rigid base behind its pad.
    ``collision_free``: the gripper's check accepted the grasp (None: no gripper, or not
    checked); ``clearance`` a certified lower bound of the object's distance to the gripper's
    rigid bodies (negative: it reaches into them, by at most the gripper's tolerance when
    accepted).
    """

    cost: float
    objective: float
    alpha: float
    beta: float
    t: float
    c1: FloatArray
    c2: FloatArray
    n1: FloatArray
    n2: FloatArray
    pointing: FloatArray
    swapped: bool
    gamma_a: float
    gamma_b: float
    centre: FloatArray
    com_distance: float
    opening: float
    opening_margin: float
    standoff1: float
    standoff2: float
    tip: TipShape
    collision_free: bool | None = None
    clearance: float | None = None
    #: the planner's holding score (N): the pull model's least break force over the choice's
    #: directions, capped (None: not scored, as in the paper's mode)
    holds: float | None = None


@dataclass(frozen=True)
class GraspPlan:
    """The planner's answer for one object and fingertip pair.

    ``best`` is the grasp the plan returns (None when ``feasible`` is False): the one of least
    objective, or, with a holding score (the realistic default of :func:`tipforge.plan`),
    the one of least objective among those that hold the most
    (:func:`tipforge.top_grasps.by_holding`). ``levels``
    holds per level: lines cast, contact pairs that passed the feasibility tests
    (``feasible_lines``), candidates (pairs × t, ``evaluated``), candidates with enough points
    (``scored``), candidates not scored exactly (``pruned``: skipped by the exact method's bound
    or left behind by the screen) and candidates the gripper's check rejected (``rejected``).
    ``searched`` holds each level's contacts of feasible pairs (Fig 5); ``top`` the best
    distinct grasps among the candidates scored exactly (collision-free with a gripper);
    ``centres`` every candidate centre, ``searched_centres`` those whose first level was
    searched in full.
    ``com`` is the object's centre of mass (uniform density; the surface's area centroid where
    the mesh is not closed). ``widened`` counts the widening rounds the search needed
    (:attr:`PlannerParams.widen`); ``note`` says how the search ended when that is news: a
    grasp found only by widening, grasps the ``accept`` test refused, a grasp found only by
    searching past the refused grasps' places, or why there is none (no contact pair passed
    the feasibility tests on any line cast, every candidate collided with the gripper until
    the widening budget was spent, or the accept test refused every grasp asked). Searches
    past refused places (:func:`tipforge.planner._held_elsewhere`) add to ``searched``,
    ``centres`` and ``searched_centres`` but not to ``levels``, and leave ``top`` the one grasp
    they found.
    """

    feasible: bool
    best: Grasp | None
    top: tuple[Grasp, ...]
    levels: tuple[dict[str, int], ...]
    searched: tuple[FloatArray, ...]
    centres: FloatArray
    searched_centres: FloatArray
    com: FloatArray
    seconds: float
    method: str
    mode: str
    gripper: str | None
    widened: int = 0
    note: str = ""
    #: the executable grasp of least objective (eq. 12 and the centre-of-mass term): ``best``
    #: itself where the plan chooses by fit, the grasp it passed over where it chooses by
    #: holding (the paper's Fig 11 is drawn from both)
    best_fit: Grasp | None = None

    @property
    def cost(self) -> float:
        """The best grasp's cost (eq. 12, m²); infinite when there is no feasible grasp."""
        return float("inf") if self.best is None else self.best.cost


@dataclass(frozen=True)
class Centre:
    """A grasp centre and the frame its lines' spherical angles refer to (``d(0, 0)`` is the
    frame's first axis)."""

    point: FloatArray
    frame: FloatArray
