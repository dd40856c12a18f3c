"""How the two models of holding agree (:mod:`tipforge.stability`, the quasi-static pull
model, and :mod:`tipforge.physics`, MuJoCo), over ``physics_check`` rows: per direction the
rank correlation of their break forces, whether both say a designed pair beats flat, and
whether MuJoCo confirms the realistic planner's choice by holding over the best fit."""

from __future__ import annotations

from typing import Any

import numpy as np

from tipforge.defaults import DYNAMOMETER_LIMIT, forces_tie
from tipforge.physics import CHECK_DIRECTIONS

#: Share of the plans whose choice by holding MuJoCo must confirm (the chosen grasp holds at
#: least as much as the best-fitting one, within the verdict's tie band) for the report to
#: call the realistic default's choice confirmed: a decision, not a property of either model.
CHOICE_CONFIRMED = 0.80


def choice_check(rows: Any) -> dict[str, Any]:
    """Whether MuJoCo confirms the choice by holding, over ``physics_check`` rows (a
    DataFrame with its ``grasp`` column): per plan whose chosen grasp differs from its best
    fit, the least force over the directions both were pulled in, by each model; confirmed
    where MuJoCo's chosen least is at least the best fit's or ties it (max(1 N, 10 %),
    capped at the dynamometer's 30 N). ``confirmed`` is None with no such plan."""
    out: dict[str, Any] = {"plans": 0, "confirmed": None, "share": None, "exceptions": []}
    if rows is None or not len(rows) or "grasp" not in rows:
        return out
    fit = rows[rows.grasp == "best fit"]
    plans = []
    for (obj, pair), g in fit.groupby(["object", "pair"], sort=False):
        own = rows[(rows.object == obj) & (rows.pair == pair) & (rows.grasp == "chosen")
                   & rows.direction.isin(set(g.direction))]
        if own.empty:
            continue
        cap = DYNAMOMETER_LIMIT
        mj = (min(float(own.mujoco_force.min()), cap), min(float(g.mujoco_force.min()), cap))
        md = (min(float(own.model_force.min()), cap), min(float(g.model_force.min()), cap))
        ok = mj[0] >= mj[1] or forces_tie(*mj)
        plans.append({"object": obj, "pair": pair, "mujoco_chosen": mj[0],
                      "mujoco_best_fit": mj[1], "model_chosen": md[0], "model_best_fit": md[1],
                      "confirmed": ok})
    if not plans:
        return out
    held = sum(p["confirmed"] for p in plans)
    share = held / len(plans)
    return {"plans": len(plans), "confirmed_plans": held, "share": share,
            "confirmed": share >= CHOICE_CONFIRMED,
            "exceptions": [p for p in plans if not p["confirmed"]]}


def agreement(rows: Any, flat: str = "flat-flat") -> dict[str, Any]:
    """How the two models agree over ``physics_check`` rows (a DataFrame): per direction the
    Spearman rank correlation of their break forces over plans (None, with which side is
    constant, where one side's forces do not vary: a rank correlation is undefined there) and
    the median ratio MuJoCo / model; and per (object, designed pair) whether both say the
    designed pair beats the flat one (break force, minimum over the checked directions), with
    the cases where they disagree."""
    out: dict[str, Any] = {"directions": {}}
    if "grasp" in rows:  # the plans' own grasps, in the check's directions
        rows = rows[(rows.grasp == "chosen") & rows.direction.isin(CHECK_DIRECTIONS)]
    for d, g in rows.groupby("direction"):
        ok = g.model_force > 0
        ratio = float((g.mujoco_force[ok] / g.model_force[ok]).median()) if ok.any() else None
        out["directions"][d] = {"plans": len(g), **_rank_correlation(g.model_force,
                                                                     g.mujoco_force),
                                "median_ratio": ratio}
    every = rows.groupby(["object", "pair"])[["model_force", "mujoco_force"]].min()
    out["spearman_min"] = _rank_correlation(every.model_force, every.mujoco_force)["spearman"]
    verdicts = []
    for obj, g in every.reset_index().groupby("object"):
        base = g[g.pair == flat]
        if base.empty:
            continue
        for r in g[g.pair != flat].itertuples():
            verdicts.append({"object": obj, "pair": r.pair,
                             "model_beats_flat": bool(r.model_force > base.model_force.iloc[0]),
                             "mujoco_beats_flat": bool(r.mujoco_force
                                                       > base.mujoco_force.iloc[0])})
    same = [v for v in verdicts if v["model_beats_flat"] == v["mujoco_beats_flat"]]
    out["beats_flat_agree"] = f"{len(same)}/{len(verdicts)}"
    out["beats_flat_agreement"] = len(same) / len(verdicts) if verdicts else None
    out["disagree"] = [v for v in verdicts if v not in same]
    return out


def _rank_correlation(model: Any, mujoco: Any) -> dict[str, Any]:
    """Spearman's ρ of two samples, or None with the side whose values are all equal (or
    "too few plans" below three)."""
    from scipy.stats import spearmanr

    if len(model) < 3:
        return {"spearman": None, "constant": "too few plans"}
    flat = [name for name, v in (("model", model), ("MuJoCo", mujoco))
            if float(np.ptp(np.asarray(v, dtype=np.float64))) <= 1e-9]
    if flat:
        return {"spearman": None, "constant": " and ".join(flat) + " constant"}
    return {"spearman": float(spearmanr(model, mujoco).statistic), "constant": ""}
