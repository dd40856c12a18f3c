"""One run's configuration: its catalogs, seed and sampling density, and the parameters of its
design, evaluate and physics stages, built and checked once (from the command line's options,
from a YAML file, or from a deployment's parameters) and recorded whole in the run's manifest,
so that ``tipforge config show RUN > run.yaml`` and ``tipforge run --config run.yaml`` make
the same run again.

The file has the shape of :meth:`RunConfig.as_mapping`; every key is optional (the defaults of
:mod:`tipforge.defaults`), unknown keys are refused, paths are relative to the file::

    training: catalog/training.yaml        # default: the shipped catalog
    benchmark: catalog/benchmark.yaml
    seed: 0                                 # of all sampling
    density: 1.0e6                          # surface samples per m², in every stage
    design:
      k: null                               # null: the elbow of W(K) decides
      k_max: 8
      clustering: exact                     # or ucs (Algorithm 1), heuristic (large N)
      hops: 12
      tip: {width: 0.020, length: 0.020, depth: 0.025}
    evaluate:
      planner: realistic                    # or paper (Algorithm 2 to the letter)
      gripper: null                         # a gripper file; null: the catalog's, else Baxter's
      iterations: 9
      robustness_samples: 24
      pairs: null                           # e.g. [I-II, flat-flat]; null: every pair
      seed: null                            # null: the run's seed
      density: null                         # null: the run's density
    physics: false                          # check the pull test in MuJoCo after evaluating

Pure values: reading the catalogs and the gripper file is the stages' business
(:func:`tipforge.app.evaluation.inputs`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tipforge.catalog import safe_yaml, show
from tipforge.checks import tip_side_problem
from tipforge.defaults import (
    BASIN_HOPS,
    DEFAULT_SEED,
    DENSITY_RANGE,
    K_MAX,
    PIPELINE_PLANNER_ITERATIONS,
    PIPELINE_ROBUSTNESS_SAMPLES,
    SAMPLING_DENSITY,
    TIP_DEPTH,
    TIP_LENGTH,
    TIP_WIDTH,
)
from tipforge.errors import TipforgeError

if TYPE_CHECKING:  # the stages load the numerical core: `import cli` stays light without it
    from tipforge.app.designing import DesignParams
    from tipforge.app.evaluation import EvaluateParams


class RunConfigError(TipforgeError):
    """A run configuration that cannot be used; names its source, the key and the value."""


@dataclass(frozen=True)
class DesignConfig:
    """The design stage's own settings (the seed and density are the run's)."""

    k: int | None = None
    k_max: int = K_MAX
    clustering: str = "exact"
    hops: int = BASIN_HOPS
    #: The pad box (width, length, depth), m: :class:`tipforge.contact.TipShape`'s.
    tip: tuple[float, float, float] = (TIP_WIDTH, TIP_LENGTH, TIP_DEPTH)


@dataclass(frozen=True)
class EvaluateConfig:
    """The evaluate stage's settings; ``seed`` and ``density`` default to the run's."""

    planner: str = "realistic"
    gripper: str | None = None
    iterations: int = PIPELINE_PLANNER_ITERATIONS
    robustness_samples: int = PIPELINE_ROBUSTNESS_SAMPLES
    pairs: tuple[str, ...] | None = None
    seed: int | None = None
    density: float | None = None


@dataclass(frozen=True)
class RunConfig:
    """A whole run: :func:`run_config` builds one from a mapping and checks every value."""

    training: str | None = None
    benchmark: str | None = None
    seed: int = DEFAULT_SEED
    density: float = SAMPLING_DENSITY
    design: DesignConfig = field(default_factory=DesignConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)
    physics: bool = False

    @property
    def evaluate_seed(self) -> int:
        return self.seed if self.evaluate.seed is None else self.evaluate.seed

    @property
    def evaluate_density(self) -> float:
        return self.density if self.evaluate.density is None else self.evaluate.density

    def design_params(self) -> DesignParams:
        """The design stage's parameters."""
        from tipforge.app.designing import DesignParams
        from tipforge.contact import TipShape

        d = self.design
        return DesignParams(tip=TipShape(*d.tip), density=self.density, seed=self.seed,
                            k_max=d.k_max, clustering=d.clustering, k=d.k, hops=d.hops)

    def evaluate_params(self, gripper: str | None) -> EvaluateParams:
        """The evaluate stage's :class:`tipforge.app.evaluation.EvaluateParams` with
        ``gripper``, the gripper file the evaluation reads
        (:func:`tipforge.app.evaluation.inputs` resolves it: this config's, else the
        catalog's; ``None``, Baxter's)."""
        from tipforge.app.evaluation import evaluate_params

        e = self.evaluate
        return evaluate_params(
            seed=self.evaluate_seed, iterations=e.iterations,
            robustness_samples=e.robustness_samples,
            pairs=None if e.pairs is None else list(e.pairs), planner=e.planner,
            gripper=gripper, density=self.evaluate_density)

    def resolved(self, training: str | None = None, benchmark: str | None = None,
                 gripper: str | None = None) -> RunConfig:
        """This configuration as a run records it: the catalogs and gripper file it read, the
        evaluation's seed and density written out (a record reproduces the run on its own)."""
        evaluate = replace(self.evaluate, seed=self.evaluate_seed,
                           density=self.evaluate_density,
                           gripper=gripper if gripper is not None else self.evaluate.gripper)
        return replace(self, training=training if training is not None else self.training,
                       benchmark=benchmark if benchmark is not None else self.benchmark,
                       evaluate=evaluate)

    def with_k(self, k: int | None) -> RunConfig:
        return replace(self, design=replace(self.design, k=k))

    def as_mapping(self) -> dict[str, Any]:
        """The configuration as plain values (the file's shape; JSON and YAML alike)."""
        d, e = self.design, self.evaluate
        return {"training": self.training, "benchmark": self.benchmark, "seed": self.seed,
                "density": self.density,
                "design": {"k": d.k, "k_max": d.k_max, "clustering": d.clustering,
                           "hops": d.hops, "tip": dict(zip(_TIP_KEYS, d.tip, strict=True))},
                "evaluate": {"planner": e.planner, "gripper": e.gripper,
                             "iterations": e.iterations,
                             "robustness_samples": e.robustness_samples,
                             "pairs": None if e.pairs is None else list(e.pairs),
                             "seed": e.seed, "density": e.density},
                "physics": self.physics}


# --- building one from a mapping ---------------------------------------------------------------

_TOP = {"training", "benchmark", "seed", "density", "design", "evaluate", "physics"}
_DESIGN = {f.name for f in fields(DesignConfig)}
_EVALUATE = {f.name for f in fields(EvaluateConfig)}
_TIP_KEYS = ("width", "length", "depth")
_TIP = set(_TIP_KEYS)


def run_config(mapping: Mapping[str, Any] | None, source: str = "run configuration",
               base: Path | None = None) -> RunConfig:
    """A checked :class:`RunConfig` from ``mapping`` (the file's shape; ``None``: every
    default). ``source`` names it in errors (a file, "--config", a deployment); relative paths
    resolve against ``base`` when given. Raises :class:`RunConfigError` naming the key."""
    m = _mapping({} if mapping is None else mapping, source, "", _TOP)
    d = _section(m, "design", source, "design", _DESIGN)
    e = _section(m, "evaluate", source, "evaluate", _EVALUATE)
    tip = _section(d, "tip", source, "design.tip", _TIP)
    design = DesignConfig(
        k=_count(d.get("k"), source, "design.k", optional=True),
        k_max=_count(d.get("k_max", K_MAX), source, "design.k_max"),
        clustering=_text(d.get("clustering", "exact"), source, "design.clustering"),
        hops=_count(d.get("hops", BASIN_HOPS), source, "design.hops"),
        tip=_tip(tip, source))
    evaluate = EvaluateConfig(
        planner=_text(e.get("planner", "realistic"), source, "evaluate.planner"),
        gripper=_path(e.get("gripper"), source, "evaluate.gripper", base),
        iterations=_count(e.get("iterations", PIPELINE_PLANNER_ITERATIONS), source,
                          "evaluate.iterations"),
        robustness_samples=_count(e.get("robustness_samples", PIPELINE_ROBUSTNESS_SAMPLES),
                                  source, "evaluate.robustness_samples"),
        pairs=_pairs(e.get("pairs"), source),
        seed=_count(e.get("seed"), source, "evaluate.seed", optional=True),
        density=_density(e.get("density"), source, "evaluate.density", optional=True))
    physics = m.get("physics", False)
    if not isinstance(physics, bool):
        raise _fail(source, "physics", "expected true or false", physics)
    config = RunConfig(training=_path(m.get("training"), source, "training", base),
                       benchmark=_path(m.get("benchmark"), source, "benchmark", base),
                       seed=_count(m.get("seed", DEFAULT_SEED), source, "seed"),
                       density=_density(m.get("density", SAMPLING_DENSITY), source, "density"),
                       design=design, evaluate=evaluate, physics=physics)
    return check_run_config(config, source)


def check_run_config(config: RunConfig, source: str = "run configuration") -> RunConfig:
    """``config`` if both stages accept their parameters (their own checks, the gripper file
    not read yet), else a :class:`RunConfigError` from ``source``."""
    try:
        config.design_params()
        config.evaluate_params(None)
    except TipforgeError as exc:
        raise RunConfigError(f"{source}: {exc}") from None
    if config.evaluate.planner == "paper" and config.evaluate.gripper is not None:
        raise RunConfigError(f"{source}: evaluate.gripper: the paper's planner has no gripper "
                             f"model, got {show(config.evaluate.gripper)} (drop it or use "
                             f"planner: realistic)")
    return config


def load_run_config(path: str | Path) -> RunConfig:
    """The run configuration of a YAML file; its relative paths resolve against its folder."""
    file = Path(path)
    if not file.is_file():
        raise RunConfigError(f"no such run configuration file: {str(file)!r}")
    try:
        raw = safe_yaml(file)
    except TipforgeError as exc:
        raise RunConfigError(str(exc)) from None
    return run_config(raw, str(file), base=file.resolve().parent)


def with_options(config: RunConfig, options: Mapping[str, Any],
                 source: str = "command line", base: Path | None = None) -> RunConfig:
    """``config`` with ``options`` (dotted keys of the file's shape, e.g. ``"design.k"``) set,
    checked again: the command line's options over a file's values (their relative paths
    against ``base``). The run's ``seed`` and ``density`` set anew also set the evaluation's
    (a recorded configuration writes those out), so an option means the whole run."""
    mapping = config.as_mapping()
    for key, value in options.items():
        *parents, leaf = key.split(".")
        node = mapping
        for p in parents:
            node = node[p]
        if leaf not in node:
            raise KeyError(f"no run configuration key {key!r}")  # a bug of the caller
        node[leaf] = list(value) if isinstance(value, tuple) else value
        if key in ("seed", "density"):
            mapping["evaluate"][key] = None
    return run_config(mapping, source, base=base)


def merged(config: Mapping[str, Any] | None, overrides: Mapping[str, Any] | None
           ) -> dict[str, Any]:
    """``overrides`` (a mapping of the file's shape, any part of it) over ``config``, section
    by section: a deployment's served configuration with one run's changes, e.g.
    ``{"evaluate": {"pairs": ["I-II"]}}``."""
    out = dict(config or {})
    for key, value in (overrides or {}).items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merged(out[key], value)
        else:
            out[key] = value
    return out


def _fail(source: str, key: str, expected: str, value: Any) -> RunConfigError:
    # a command-line option (source "--hops") names its value itself
    where = source if source.startswith("--") else f"{source}: {key}"
    return RunConfigError(f"{where}: {expected}, got {show(value)}")


def _mapping(value: Any, source: str, key: str, allowed: set[str]) -> dict[str, Any]:
    where = key or "top level"
    if not isinstance(value, Mapping):
        raise _fail(source, where, "expected a mapping", value)
    unknown = sorted(set(map(str, value)) - allowed)
    if unknown:
        raise RunConfigError(f"{source}: {where}: unknown key {show(unknown[0])} (allowed: "
                             f"{', '.join(sorted(allowed))})")
    return dict(value)


def _section(m: dict[str, Any], key: str, source: str, where: str,
             allowed: set[str]) -> dict[str, Any]:
    """A sub-mapping (absent or null: every default; anything else must be a mapping)."""
    value = m.get(key)
    return {} if value is None else _mapping(value, source, where, allowed)


def _count(value: Any, source: str, key: str, optional: bool = False) -> Any:
    """An integer (its range is the stage's own check, with the limit's origin)."""
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(source, key, "expected an integer", value)
    return value


def _positive(value: Any, source: str, key: str, optional: bool = False) -> Any:
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            value > 0 and value != float("inf")):
        raise _fail(source, key, f"expected a finite {key.rsplit('.', 1)[-1]} > 0", value)
    return float(value)


def _density(value: Any, source: str, key: str, optional: bool = False) -> Any:
    """A sampling density within ``defaults.DENSITY_RANGE`` (samples per m²)."""
    v = _positive(value, source, key, optional)
    low, high = DENSITY_RANGE
    if v is not None and not low <= v <= high:
        hint = (f"; per m², not per mm²: {v:g} per mm² is {v * 1e6:g} per m²"
                if low <= v * 1e6 <= high else "")
        raise _fail(source, key, f"expected samples per m² from {low:g} (10 mm apart) to "
                                 f"{high:g} (0.1 mm apart){hint}", value)
    return v


def _text(value: Any, source: str, key: str) -> str:
    if not isinstance(value, str) or not value:
        raise _fail(source, key, "expected a non-empty string", value)
    return value


def _path(value: Any, source: str, key: str, base: Path | None) -> str | None:
    if value is None:
        return None
    text = _text(value, source, key)
    if "://" in text or base is None or Path(text).is_absolute():
        return text
    return str((base / text).resolve())


def _pairs(value: Any, source: str) -> tuple[str, ...] | None:
    if value is None:
        return None
    if isinstance(value, str) or not isinstance(value, list | tuple) or not value:
        raise _fail(source, "evaluate.pairs", "expected a non-empty list of pairs such as "
                    "[I-II, flat-flat], or null", value)
    return tuple(_text(p, source, f"evaluate.pairs[{i}]") for i, p in enumerate(value))


def _tip(tip: dict[str, Any], source: str) -> tuple[float, float, float]:
    defaults = dict(zip(_TIP_KEYS, DesignConfig().tip, strict=True))
    w, length, h = (_tip_side(tip.get(k, defaults[k]), source, f"design.tip.{k}")
                    for k in _TIP_KEYS)
    return (w, length, h)


def _tip_side(value: Any, source: str, key: str) -> float:
    """A side of the fingertip box within ``defaults.TIP_SIZE_RANGE`` (m)."""
    v = float(_positive(value, source, key))
    wrong = tip_side_problem(v)
    if wrong:
        raise _fail(source, key, f"expected a side {wrong}", value)
    return v
