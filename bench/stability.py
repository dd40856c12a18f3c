"""Benchmark: the pull-test model's speed, and its agreement with MuJoCo.

Part 1, the model on one (object, pair) of a 16 k-face scan (the tennis ball, a cap against a
flat pad, planned at the pipeline's settings): the compiled wrench (tipforge.pad_kernel) against
its numpy reference on the same poses (equal forces, the ratio), and the model's full evaluation
of a plan (the six-direction pull and the pipeline's 24 robustness samples) with each, in the
same run.

Part 2 (``--physics``): the model against MuJoCo (tipforge.physics) on a run of the shipped
benchmark and on the 16 meshes of ../shared/meshes (fresh runs, or ``--run`` / ``--shared-run``):
the flat pair and the designed pair of lowest median residual on every object, the paper's four
directions, the object free; per direction Spearman's ρ over plans (or why it is undefined) and
the median ratio MuJoCo / model, "designed beats flat" (minimum over the four directions)
agreed, the seconds per simulated pull, and whether a second check of the same plans gives the
same forces (reproducible for a seed). Final line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent))

from tipforge import equilibrium
from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.contact import TipShape
from tipforge.defaults import PIPELINE_PLANNER_ITERATIONS, PIPELINE_ROBUSTNESS_SAMPLES
from tipforge.fingertip import design, flat
from tipforge.planner import PlannerParams, plan
from tipforge.robustness import robustness
from tipforge.stability import StabilityParams, as_grasp, hold, pull_test
from tipforge.training import catalog_areas

ROOT = Path(__file__).resolve().parents[1]
MESH = ROOT.parent / "shared" / "meshes" / "ycb" / "056_tennis_ball.ply"
#: Random poses the two wrenches are compared on (a Newton iteration's probes are a few dozen).
POSES = 400


def reference_wrench(hs: equilibrium.Holds, x: np.ndarray, gid: np.ndarray
                     ) -> equilibrium.Wrench:
    """:func:`tipforge.equilibrium.wrench` by the numpy reference, grasp by grasp."""
    out = [equilibrium.wrench_reference(hs.holds[g], x[gid == g]) for g in np.unique(gid)]
    order = np.concatenate([np.flatnonzero(gid == g) for g in np.unique(gid)])
    back = np.argsort(order)
    return equilibrium.Wrench(
        force=np.concatenate([w.force for w in out])[back],
        torque=np.concatenate([w.torque for w in out])[back],
        loads=np.concatenate([w.loads for w in out])[back],
        held=np.concatenate([w.held for w in out])[back])


def evaluation(mesh: trimesh.Trimesh, grasp: object, tips: tuple) -> tuple[float, dict, float]:
    """The model's full evaluation of a plan: seconds, forces, robustness success."""
    t0 = time.perf_counter()
    test = pull_test(mesh, grasp, *tips, rng=0)
    rob = robustness(mesh, grasp, *tips, samples=PIPELINE_ROBUSTNESS_SAMPLES, rng=1)
    return time.perf_counter() - t0, test.force, rob.success


def model_part() -> dict:
    if not MESH.is_file():
        sys.exit(f"bench/stability.py needs the shared test mesh {MESH}")
    mesh = trimesh.load(MESH, force="mesh")
    tip = TipShape()
    areas = catalog_areas(load_catalog(shipped_catalog("training")), tip, 1e6, seed=0)
    cap = design([a.area.points for a in areas if a.object == "ball"], tip)
    tips = (cap, flat(tip))
    grasp = plan(mesh, *tips, PlannerParams(iterations=PIPELINE_PLANNER_ITERATIONS), rng=0)
    h = hold(mesh, as_grasp(grasp), *tips, StabilityParams(), np.random.default_rng(0))
    hs = equilibrium.Holds([h])
    x = np.random.default_rng(2).normal(scale=[3e-4] * 3 + [1e-3] * 3, size=(POSES, 6))
    gid = np.zeros(POSES, dtype=np.int64)
    equilibrium.wrench(hs, x[:2], gid[:2])  # compiled (or loaded from the cache) outside the clock
    t0 = time.perf_counter()
    fast = equilibrium.wrench(hs, x, gid)
    t_fast = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = reference_wrench(hs, x, gid)
    t_ref = time.perf_counter() - t0
    diff = float(max(np.max(np.abs(fast.force - ref.force)),
                     np.max(np.abs(fast.torque - ref.torque))))
    evaluation(mesh, grasp, tips)  # warm
    s_fast, forces, success = evaluation(mesh, grasp, tips)
    kernel = equilibrium.wrench
    equilibrium.wrench = reference_wrench  # type: ignore[assignment]
    try:
        s_ref, forces_ref, success_ref = evaluation(mesh, grasp, tips)
    finally:
        equilibrium.wrench = kernel  # type: ignore[assignment]
    same = max(abs(forces[d] - forces_ref[d]) for d in forces)
    print(f"mesh {MESH.name}: {len(mesh.faces)} faces; pair cap-flat; grasp cost "
          f"{grasp.cost:.3g}")
    print(f"wrench at {POSES} poses: compiled {t_fast * 1e3:.1f} ms, numpy reference "
          f"{t_ref * 1e3:.1f} ms, ratio {t_ref / t_fast:.1f}x, max |difference| {diff:.1e}")
    listed = ", ".join(f"{d} {f:.1f}" for d, f in forces.items())
    print(f"full evaluation (six-direction pull + {PIPELINE_ROBUSTNESS_SAMPLES} robustness "
          f"samples): compiled {s_fast:.2f} s (target 3 s), numpy reference {s_ref:.2f} s, "
          f"ratio {s_ref / s_fast:.1f}x; break forces {listed} N; max |difference| "
          f"{same:.1e} N; robustness {success:.2f} ({success_ref:.2f})")
    return {"faces": len(mesh.faces), "wrench_compiled_ms": round(t_fast * 1e3, 2),
            "wrench_reference_ms": round(t_ref * 1e3, 2), "wrench_ratio": round(t_ref / t_fast, 1),
            "wrench_max_difference": diff, "evaluation_s": round(s_fast, 3),
            "evaluation_reference_s": round(s_ref, 3), "evaluation_ratio": round(s_ref / s_fast, 1),
            "evaluation_max_difference_n": same}


def _fresh_run(work: Path, benchmark: Path | None) -> Path:
    print(f"tipforge run on {'the shipped catalogs' if benchmark is None else benchmark} ...",
          flush=True)
    cmd = [str(Path(sys.executable).parent / "tipforge"), "run", "--runs-root", str(work)]
    if benchmark is not None:
        cmd += ["--benchmark", str(benchmark)]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if out.returncode not in (0, 1):
        sys.exit(f"tipforge run failed ({out.returncode}):\n{out.stdout[-3000:]}")
    return sorted(work.glob("run-*"))[-1]


def check(run: Path, label: str) -> dict:
    """The physics check of a run's plans (the physics stage's own computation), twice."""
    import pandas as pd

    from tipforge.app import physics_check
    from tipforge.app.runview import RunView
    from tipforge.physics_agreement import agreement

    rows, t0 = [], time.perf_counter()
    view = RunView.load(run)
    jobs = physics_check.physics_jobs(view)
    for obj, pairs in jobs:
        rows += physics_check.physics_object(view, obj, pairs)
    seconds = time.perf_counter() - t0
    df = pd.DataFrame(rows)
    again = pd.DataFrame([r for obj, pairs in jobs[:2]
                          for r in physics_check.physics_object(RunView.load(run), obj, pairs)])
    same = bool(np.array_equal(df.mujoco_force.to_numpy()[:len(again)],
                               again.mujoco_force.to_numpy()))
    a = agreement(df)
    per_pull = seconds / max(len(df), 1)
    print(f"{label}: {len(df)} simulated pulls, {per_pull:.2f} s each (target 2 s); designed "
          f"beats flat agreed on {a['beats_flat_agree']}; a second check of "
          f"{len(again)} pulls {'gives the same forces' if same else 'DIFFERS'}")
    for d, v in a["directions"].items():
        rho = "undefined (" + v["constant"] + ")" if v["spearman"] is None else \
            f"{v['spearman']:.2f}"
        ratio = "-" if v["median_ratio"] is None else f"{v['median_ratio']:.2f}"
        print(f"  {d}: Spearman {rho}, median MuJoCo / model {ratio} over {v['plans']} plans")
    for v in a["disagree"]:
        print(f"  disagree: {v['object']} × {v['pair']}: model "
              f"{'beats' if v['model_beats_flat'] else 'does not beat'} flat")
    return {"pulls": len(df), "s_per_pull": round(per_pull, 3), "reproducible": same,
            **{k: a[k] for k in ("directions", "spearman_min", "beats_flat_agree")}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--physics", action="store_true",
                        help="part 2: the model against MuJoCo")
    parser.add_argument("--run", type=Path, help="a run of the shipped benchmark to check")
    parser.add_argument("--shared-run", type=Path,
                        help="a run of the shared meshes to check (default: a fresh one)")
    args = parser.parse_args()
    figures = {"bench": "stability", "model": model_part()}
    if args.physics:
        from shared import write_catalog

        with tempfile.TemporaryDirectory() as tmp:
            shipped = args.run or _fresh_run(Path(tmp) / "shipped", None)
            figures["shipped"] = check(shipped, "shipped benchmark")
            shared = args.shared_run or _fresh_run(
                Path(tmp) / "shared", write_catalog(Path(tmp) / "meshes"))
            figures["shared"] = check(shared, "shared meshes")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
