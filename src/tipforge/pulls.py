"""Pulls followed from rest: the pull-test model's "Pull" (:mod:`tipforge.stability` states
it). A grasp at rest is pulled along a direction (a force, or a torque about an axis) in small
steps, the other five degrees of freedom in equilibrium at every step
(:func:`tipforge.equilibrium.solve`), until the object leaves or the pull holds what was asked;
the peak resistance is the break force.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tipforge.checks import FloatArray
from tipforge.equilibrium import Holds, complement, residual, solve

#: A pull ends when the object has turned this far from rest (10°, as far as it may turn to
#: rest: the pads no longer seat on the contact areas the grasp was planned for).
PULL_ANGLE = float(np.radians(10.0))
#: The first steps of a pull, as fractions of its first full step: the pads' stick is spent and
#: the far pad unloads within a fraction of a millimetre, where a path followed in whole steps
#: loses its equilibrium branch.
LEAD_STEPS = (0.05, 0.15, 0.3, 0.6)
#: Halvings of a pull step that finds no equilibrium before the object is taken to have left
#: (3: an eighth of a step, 31 µm at the defaults).
HALVINGS = 3


# --- pulls -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Path:
    """Pulls followed from rest (P,): the resistance at every equilibrium each reached (a list
    of P arrays, N), the peak, and the turn (rad) at the peak."""

    resistance: list[FloatArray]
    peak: FloatArray
    turn: FloatArray


def pull_steps(travel: float, steps: int) -> FloatArray:
    """The displacements (m) a pull is followed at: ``steps`` equal steps to ``travel``, the
    first one led into by ``LEAD_STEPS``."""
    even = np.linspace(0.0, travel, steps + 1)[1:]
    return np.concatenate([np.array(LEAD_STEPS) * even[0], even])


def follow(hs: Holds, gid: np.ndarray, rest: FloatArray, g: FloatArray, travel: float,
           steps: int, hold_at: float = np.inf, least: bool = False) -> Path:
    """Resistance along the pulls ``g`` (P, 6: a unit force direction in its first three
    coordinates, or a unit torque axis in its last three) of grasps ``gid`` (P,) from their rest
    poses (P, 6), followed by ``travel`` (m, of arc at the pad's length for a torque) in
    ``steps``, the other five degrees of freedom in equilibrium at every step (stability module
    doc, "Pull"). A step that finds no equilibrium is halved (``HALVINGS`` times) before the pull
    is taken to have left; a pull whose resistance reaches ``hold_at`` (N) stops (it holds).
    With ``least``, only each grasp's least peak over its pulls is wanted: a pull also stops
    once its resistance reaches the least peak among its grasp's finished pulls (it cannot be
    the least), so every grasp's least peak is the one the full pulls give, and the other
    peaks are lower bounds."""
    basis = complement(g)
    state = _PathState(len(g), hold_at, gid if least else None)
    for s in pull_steps(travel, steps):
        for _ in range(HALVINGS + 1):
            rows = np.flatnonzero(state.alive & (state.reached < s))
            if not len(rows):
                break
            target = np.where(state.trying[rows] > state.reached[rows], state.trying[rows], s)
            got = solve(hs, gid[rows], rest[rows] + target[:, None] * g[rows], basis[rows],
                        state.z[rows], _unclipped)
            angle = np.linalg.norm(got.x[:, 3:] - rest[rows, 3:], axis=1) / hs.length
            ok = got.converged & (angle <= PULL_ANGLE)
            resist = -np.einsum("pk,pk->p", residual(hs, got.w), g[rows])
            state.accept(rows[ok], target[ok], got.z[ok], resist[ok], angle[ok])
            bad = rows[~ok]  # halve towards the last equilibrium
            state.trying[bad] = 0.5 * (state.reached[bad] + target[~ok])
        state.alive &= state.reached >= s  # no equilibrium within the halvings: it left
        state.bound_by_finished()
    return Path(resistance=state.resistance(), peak=np.maximum(state.peak, 0.0),
                turn=state.turn)


class _PathState:
    """Where each pull of :func:`follow` has got to."""

    def __init__(self, count: int, hold_at: float, groups: np.ndarray | None) -> None:
        self.hold_at = np.full(count, float(hold_at))
        self.groups = groups
        self.z = np.zeros((count, 5))
        self.reached = np.zeros(count)
        self.trying = np.zeros(count)
        self.alive = np.ones(count, dtype=bool)
        self.peak = np.full(count, -np.inf)
        self.turn = np.zeros(count)
        self.history: list[tuple[np.ndarray, FloatArray]] = []

    def accept(self, rows: np.ndarray, at: FloatArray, z: FloatArray, resist: FloatArray,
               angle: FloatArray) -> None:
        self.reached[rows], self.z[rows], self.trying[rows] = at, z, 0.0
        higher = resist > self.peak[rows]
        self.peak[rows[higher]] = resist[higher]
        self.turn[rows[higher]] = angle[higher]
        self.history.append((rows, resist))
        self.alive[rows[resist >= self.hold_at[rows]]] = False

    def bound_by_finished(self) -> None:
        """With groups, each pull of a group stops at the least peak of its finished pulls."""
        if self.groups is None or self.alive.all():
            return
        done = ~self.alive
        least = np.full(int(self.groups.max()) + 1, np.inf)
        np.minimum.at(least, self.groups[done], np.maximum(self.peak[done], 0.0))
        self.hold_at = np.minimum(self.hold_at, least[self.groups])
        self.alive &= ~(self.peak >= self.hold_at)

    def resistance(self) -> list[FloatArray]:
        """Each pull's resistance at every equilibrium it reached, in order (N)."""
        out: list[list[float]] = [[] for _ in range(len(self.z))]
        for rows, resist in self.history:
            for r, v in zip(rows, resist, strict=True):
                out[int(r)].append(float(v))
        return [np.array(v) for v in out]


def _unclipped(x: FloatArray) -> FloatArray:
    return x
