"""Options shared by several commands, declared once, and the run configuration a command's
options describe (:mod:`tipforge.app.run_config`): a ``--config`` file's values, then every option
given on the command line over them."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any

import typer

from tipforge.app.run_config import RunConfig, load_run_config, with_options

Config = Annotated[Path | None, typer.Option(
    "--config", help="A run configuration (YAML: the whole run in one reviewed file, "
                     "`tipforge config show RUN` writes one); options given beside it win")]
Training = Annotated[Path | None, typer.Option(help="Training catalog (default: shipped)")]
Benchmark = Annotated[Path | None, typer.Option(help="Benchmark catalog (default: shipped)")]
RunsRoot = Annotated[str, typer.Option(
    help="Where run directories are created: a path or a file:// URL")]
Seed = Annotated[int, typer.Option(help="Seed of all sampling (an integer ≥ 0)")]
Density = Annotated[float, typer.Option(help="Surface samples per m²")]
FixedK = Annotated[int | None, typer.Option(help="Fix the number of primitives (default: elbow)")]
Iterations = Annotated[int, typer.Option(
    help="Planner samples per range (Algorithm 2); keep it odd (the search frame's axes stay "
         "on the grid); 13 lowers the residual by a few percent at 1.4× the realistic "
         "planner's time (1.8× the paper's), but planned 68 of the shipped 70 against 9's 70 "
         "(docs/benchmarks.md)")]
Hops = Annotated[int, typer.Option(
    help="Basin hops of each fingertip's design: a count (the same seed, the same design); "
         "more are never worse and cost more (docs/benchmarks.md)")]
RobustnessSamples = Annotated[int, typer.Option(help="Perturbed grasps per plan")]
Pairs = Annotated[list[str] | None, typer.Option(
    help="A fingertip pair to evaluate, e.g. I-II (repeatable; default: every pair)")]
Planner = Annotated[str, typer.Option(
    help="Grasp planner: realistic (the gripper's bodies, limits and centre of mass) or paper "
         "(Algorithm 2 to the letter)")]
Gripper = Annotated[Path | None, typer.Option(
    help="Gripper specification (YAML; default: the benchmark catalog's, else Baxter's "
         "electric parallel gripper)")]
Runner = Annotated[str, typer.Option(help="Where tasks run: threads, processes or dask")]
Workers = Annotated[int | None, typer.Option(help="Parallel workers (default: one per core)")]
DaskAddress = Annotated[str | None, typer.Option(
    help="Scheduler of an existing Dask cluster, e.g. tcp://10.0.0.5:8786 (with --runner dask)")]
Verbose = Annotated[bool, typer.Option("--verbose", help="Show Prefect's own log lines")]
Physics = Annotated[bool, typer.Option(
    "--physics", help="Check the pull test in MuJoCo after the evaluation (opt-in; needs "
    "tipforge\\[physics])")]
KSweep = Annotated[str | None, typer.Option(
    help="Design every K of a range (2..6) or list (2,3,5) on the same training areas, one run "
         "each, and say which K holds the most objects with the fewest prints")]
KMax = Annotated[int, typer.Option(help="Largest K on the elbow curve")]
Clustering = Annotated[str, typer.Option(
    help="Clustering of every K: exact (branch and bound, proven optimal), ucs "
         "(Algorithm 1, the reference) or heuristic (large N)")]

#: Each command's options → the run configuration's keys they set. ``evaluate`` sets the
#: evaluation's own seed and density (the design the run has keeps its own).
DESIGN_KEYS = {"training": "training", "seed": "seed", "density": "density", "k": "design.k",
               "k_max": "design.k_max", "clustering": "design.clustering",
               "hops": "design.hops"}
EVALUATE_KEYS = {"benchmark": "benchmark", "iterations": "evaluate.iterations",
                 "robustness_samples": "evaluate.robustness_samples", "pair": "evaluate.pairs",
                 "planner": "evaluate.planner", "gripper": "evaluate.gripper"}
RUN_KEYS = {**DESIGN_KEYS, **EVALUATE_KEYS, "physics": "physics"}
EVALUATE_ONLY_KEYS = {**EVALUATE_KEYS, "seed": "evaluate.seed", "density": "evaluate.density"}


def given_options(ctx: typer.Context, keys: Mapping[str, str]) -> dict[str, Any]:
    """The options of ``keys`` the user gave (not left at their defaults), by config key."""
    given = {}
    for name, key in keys.items():
        source = ctx.get_parameter_source(name)  # click's ParameterSource (typer vendors it)
        if name in ctx.params and source is not None and source.name not in (
                "DEFAULT", "DEFAULT_MAP"):
            value = ctx.params[name]
            # a path as the user meant it: recorded whole, it means the same file anywhere
            given[key] = str(value.absolute()) if isinstance(value, Path) else value
    return given


def command_config(ctx: typer.Context, file: Path | None, keys: Mapping[str, str]
                   ) -> RunConfig:
    """The run configuration of a command: ``file``'s (default: every default), then each
    given option over it, each checked and named in its error (``--hops: design.hops: ...``)."""
    config = load_run_config(file) if file is not None else RunConfig()
    names = {key: name for name, key in keys.items()}
    for key, value in given_options(ctx, keys).items():
        config = with_options(config, {key: value}, f"--{names[key].replace('_', '-')}")
    return config
