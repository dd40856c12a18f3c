"""Which number of contact primitives K to design: the same training areas designed for every
K of a sweep, each design evaluated on the benchmark and recommended for
(:mod:`tipforge.recommendation`); the K that holds the most objects with the fewest prints.

Pure: the sweep's K from its text, and the verdict from each K's coverage against the number
of designs printed (the prints curve of its ``recommendation`` table).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from tipforge.app.run_config import RunConfig
from tipforge.catalog import show
from tipforge.defaults import K_MAX
from tipforge.errors import TipforgeError


class SweepError(TipforgeError):
    """A K sweep written wrong."""


#: Most K a sweep designs: each is a design and a whole evaluation (its pairs grow as K²).
MAX_SWEEP = K_MAX


def parse_k_sweep(text: str) -> list[int]:
    """The K of a sweep written ``2..6`` (a range, both ends included) or ``2,3,5`` (a
    list), each from 1 to ``defaults.K_MAX``, ascending, each once."""
    raw = str(text).strip()
    ranged = re.fullmatch(r"(\d+)\s*\.\.\s*(\d+)", raw)
    if ranged:
        low, high = int(ranged[1]), int(ranged[2])
        if low > high:
            raise SweepError(f"--k-sweep: expected a range low..high with low ≤ high, got "
                             f"{show(raw)}")
        ks = list(range(low, high + 1))
    elif re.fullmatch(r"\d+(\s*,\s*\d+)*", raw):
        ks = sorted({int(v) for v in raw.split(",")})
    else:
        raise SweepError(f"--k-sweep: expected a range such as 2..6 or a list such as 2,3,5, "
                         f"got {show(raw)}")
    if ks[0] < 1 or ks[-1] > K_MAX:
        raise SweepError(f"--k-sweep: expected every K from 1 to {K_MAX} (defaults.K_MAX), "
                         f"got {show(raw)}")
    if len(ks) < 2:
        raise SweepError(f"--k-sweep: expected at least two K to compare (one K is --k), got "
                         f"{show(raw)}")
    return ks


def check_sweep_config(config: RunConfig) -> RunConfig:
    """``config`` if a sweep can run it: the sweep sets K, its pairs follow from K, and the
    physics check is one run's (each raises, naming the key, when the config sets it)."""
    for key, given in (("design.k (--k)", config.design.k is not None),
                       ("evaluate.pairs (--pair)", config.evaluate.pairs is not None),
                       ("physics (--physics)", config.physics)):
        if given:
            raise SweepError(f"--k-sweep: {key} cannot be set with it (the sweep sets K, its "
                             f"pairs follow from K, the physics check is one run's)")
    return config


def sweep_config(config: RunConfig, k: int) -> RunConfig:
    """The run configuration of the sweep's run with K primitives."""
    return check_sweep_config(config).with_k(k)


@dataclass(frozen=True)
class SweepVerdict:
    """The K that holds the most objects (of ``objects``) with the fewest designs printed,
    those designs, and whether every K's coverage was proven optimal (the verdict compares
    them all)."""

    k: int
    prints: int
    covered: int
    objects: int
    designs: tuple[str, ...]
    optimal: bool


def sweep_rows(k: int, run_id: str, recommendation: Sequence[Mapping[str, Any]]
               ) -> list[dict[str, Any]]:
    """``sweep`` rows of one K: its exact coverage for every number of designs printed, the
    greedy coverage beside it (from its ``recommendation`` rows' prints curve)."""
    curve = [r for r in recommendation if r["question"] == "prints" and not r["asked"]]
    greedy = {r["prints"]: r["covered"] for r in curve if r["method"] == "greedy"}
    return [{"k": k, "run_id": run_id, "prints": int(r["prints"]),
             "covered": int(r["covered"]), "objects": int(r["objects"]),
             "greedy_covered": int(greedy.get(r["prints"], 0)), "designs": list(r["designs"]),
             "optimal": bool(r["optimal"])}
            for r in sorted(curve, key=lambda r: r["prints"]) if r["method"] == "exact"]


def verdict(rows: Sequence[Mapping[str, Any]]) -> SweepVerdict:
    """The most objects any K holds (with every design printed), then the fewest prints that
    reach it, then the smallest K: designing more primitives costs nothing to print until a
    design is printed, but each is a design to make and check."""
    if not rows:
        raise SweepError("k sweep: no K was evaluated")
    most = max(int(r["covered"]) for r in rows)
    best = min((r for r in rows if int(r["covered"]) == most),
               key=lambda r: (int(r["prints"]), int(r["k"])))
    return SweepVerdict(k=int(best["k"]), prints=int(best["prints"]), covered=most,
                        objects=int(best["objects"]), designs=tuple(best["designs"]),
                        optimal=all(bool(r["optimal"]) for r in rows))
