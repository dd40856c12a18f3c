"""One run configuration (tipforge.app.run_config): built and checked once from a file, the
command line's options or a deployment's parameters; recorded whole in the manifest; a run made
again from its record is the same run."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from cli import app
from tests.conftest import FLOW_ROBUSTNESS_SAMPLES, ROOT, PipelineRun
from tests.test_flows import flow_runs, task_states
from tipforge.app import runs
from tipforge.app.run_config import (
    RunConfig,
    RunConfigError,
    load_run_config,
    merged,
    run_config,
    with_options,
)
from tipforge.defaults import BASIN_HOPS, PIPELINE_PLANNER_ITERATIONS, SAMPLING_DENSITY

sys.path.insert(0, str(ROOT / "scripts"))
from compare_runs import compare


def test_defaults_are_the_stages_defaults_and_the_mapping_round_trips():
    config = run_config(None)
    assert config == RunConfig()
    assert config.design_params().hops == BASIN_HOPS
    params = config.evaluate_params(None)
    assert params.planner.iterations == PIPELINE_PLANNER_ITERATIONS
    assert params.planner.density == params.stability.density == SAMPLING_DENSITY
    assert params.planner.gripper is not None  # realistic: Baxter's gripper
    assert run_config(config.as_mapping()) == config
    changed = with_options(config, {"design.k": 3, "evaluate.pairs": ("I-II",),
                                    "density": 2e6, "evaluate.seed": 5})
    assert run_config(yaml.safe_load(yaml.safe_dump(changed.as_mapping()))) == changed
    assert changed.design_params().k == 3 and changed.design_params().density == 2e6
    assert changed.evaluate_params(None).planner.density == 2e6  # one density, every stage
    assert changed.evaluate_seed == 5 and changed.design_params().seed == config.seed
    assert changed.evaluate_params(None).pairs == (("I", "II"),)
    # the run's seed and density given anew mean the whole run, a recorded evaluation's too
    recorded = run_config(config.resolved().as_mapping())
    assert recorded.evaluate.seed == config.seed
    again = with_options(recorded, {"seed": 5, "density": 2e6})
    assert again.evaluate_seed == 5 and again.evaluate_density == 2e6
    # a deployment's served configuration with one run's changes, section by section
    served = {"benchmark": "/b.yaml", "evaluate": {"planner": "paper", "iterations": 5}}
    one = run_config(merged(served, {"evaluate": {"pairs": ["I-II"]}}))
    assert one.benchmark == "/b.yaml" and one.evaluate.planner == "paper"
    assert one.evaluate.iterations == 5 and one.evaluate.pairs == ("I-II",)


def test_a_file_resolves_its_paths_against_its_folder(tmp_path: Path):
    (tmp_path / "sub").mkdir()
    path = tmp_path / "sub" / "run.yaml"
    path.write_text("training: ../train.yaml\nbenchmark: /abs/bench.yaml\nseed: 7\n"
                    "density: 1.5e6\ndesign: {k: 2, tip: {width: 0.03}}\n"
                    "evaluate: {planner: paper, pairs: [I-I, flat-flat]}\nphysics: true\n")
    config = load_run_config(path)
    assert config.training == str(tmp_path / "train.yaml")
    assert config.benchmark == "/abs/bench.yaml"
    assert config.seed == 7 and config.design.k == 2 and config.physics
    assert config.design.tip == (0.03, 0.020, 0.025)
    assert config.design_params().tip.width == 0.03
    assert config.density == 1.5e6  # written as everyone writes it (YAML 1.1 reads a string)
    assert config.evaluate_params(None).planner.mode == "paper"
    assert config.evaluate.pairs == ("I-I", "flat-flat")


@pytest.mark.parametrize(("text", "says"), [
    ("sed: 3\n", "top level: unknown key 'sed' (allowed: benchmark, density, design"),
    ("design: {hop: 3}\n", "design: unknown key 'hop'"),
    ("design: {tip: {radius: 0.01}}\n", "design.tip: unknown key 'radius'"),
    ("design: {hops: -1}\n", "expected hops to be a count ≥ 0, got -1"),
    ("design: {hops: 100000000}\n", "expected hops to be a count ≤ 1000 (defaults.MAX_BASIN_HOPS)"),
    ("design: {hops: 1.5}\n", "design.hops: expected an integer, got 1.5"),
    ("design: {k: 0}\n", "number of primitives k ≥ 1, got 0"),
    ("design: {clustering: fast}\n", "clustering in exact, ucs, heuristic, got 'fast'"),
    ("design: {tip: {width: -0.02}}\n", "design.tip.width: expected a finite width > 0"),
    ("seed: -1\n", "seed to be an integer ≥ 0, got -1"),
    ("seed: true\n", "seed: expected an integer, got True"),
    ("density: .inf\n", "density: expected a finite density > 0, got inf"),
    # was: accepted, then a run directory left failed and Prefect ERROR lines blaming the scale
    ("density: 1.0e+308\n", "density: expected samples per m² from 10000 (10 mm apart) to "
                             "1e+08 (0.1 mm apart), got 1e+308"),
    ("density: 1.0e-300\n", "density: expected samples per m² from 10000"),
    ("evaluate: {density: 1.0e+12}\n", "evaluate.density: expected samples per m² from"),
    ("density: 2\n", "per m², not per mm²: 2 per mm² is 2e+06 per m²"),
    # was: passed config check, then an IndexError traceback, or "raise the resolution"
    ("design: {tip: {width: 1.0e+300}}\n", "design.tip.width: expected a side from 0.002 to "
                                            "0.2 m (defaults.TIP_SIZE_RANGE), got 1e+300"),
    ("design: {tip: {width: 20, length: 20}}\n", "metres, not millimetres: 20 mm is 0.02 m"),
    ("evaluate: {planner: magic}\n", "planner in realistic, paper, got 'magic'"),
    ("evaluate: {iterations: 1}\n", "iterations (iter) ≥ 2 and ≤ 64"),
    ("evaluate: {pairs: I-II}\n", "evaluate.pairs: expected a non-empty list"),
    ("evaluate: {pairs: [I]}\n", "pairs written A-B"),
    ("evaluate: {planner: paper, gripper: g.yaml}\n", "evaluate.gripper: the paper's planner"),
    ("physics: yes please\n", "physics: expected true or false"),
    ("- a list\n", "top level: expected a mapping"),
    ("design: []\n", "design: expected a mapping, got []"),
    ("evaluate: 0\n", "evaluate: expected a mapping, got 0"),
    ("seed: [1, 2\n", "not valid YAML"),
])
def test_a_bad_file_names_itself_the_key_and_the_value(tmp_path: Path, text: str, says: str):
    path = tmp_path / "run.yaml"
    path.write_text(text)
    with pytest.raises(RunConfigError) as err:
        load_run_config(path)
    assert str(err.value).startswith(str(path)) and says in str(err.value), str(err.value)


def test_the_manifest_keeps_the_whole_configuration_however_the_stages_were_started():
    design = run_config({"training": "/t.yaml", "seed": 3, "design": {"k": 2}}).resolved()
    other = run_config({"benchmark": "/b.yaml", "seed": 9, "evaluate": {"planner": "paper"}})
    after_design = runs.recorded_config(None, "design", design.as_mapping())
    after_evaluate = runs.recorded_config(after_design, "evaluate",
                                          other.resolved(benchmark="/b.yaml").as_mapping())
    whole = run_config(runs.recorded_config(after_evaluate, "physics", {"physics": True}))
    # the design as it was made, the evaluation as it was made: each stage's own seed
    assert whole.training == "/t.yaml" and whole.design.k == 2
    assert whole.design_params().seed == 3 and whole.evaluate_seed == 9
    assert whole.benchmark == "/b.yaml" and whole.evaluate.planner == "paper"
    assert whole.physics
    # a new design starts the record again
    assert runs.recorded_config(after_evaluate, "design", design.as_mapping())["benchmark"] \
        is None
    # the evaluation's seed and density written only where they are its own
    same = runs.recorded_config(None, "design", design.as_mapping())
    assert same["evaluate"]["seed"] is None and same["evaluate"]["density"] is None
    # a run whose design recorded nothing (an earlier tipforge): no record is made up
    assert runs.recorded_config(None, "evaluate", other.as_mapping()) is None


def test_config_check_prints_the_whole_configuration_or_one_line(tmp_path: Path):
    good = tmp_path / "run.yaml"
    good.write_text("design: {k: 2}\nevaluate: {pairs: [I-II]}\n")
    result = CliRunner().invoke(app, ["config", "check", str(good)])
    assert result.exit_code == 0, result.output
    shown = yaml.safe_load(result.output.rsplit("\n", 2)[0])
    assert shown["design"]["k"] == 2 and shown["training"].endswith("training.yaml")
    assert result.output.strip().endswith(f"{good}: ok")
    bad = tmp_path / "bad.yaml"
    bad.write_text("evaluate: {pairs: [I-V]}\ndesign: {k: 2}\n")
    result = CliRunner().invoke(app, ["config", "check", str(bad)])
    assert result.exit_code == 2
    assert result.output.strip() == (f"tipforge: error: {bad}: evaluate: pair 'I-V': no "
                                     f"fingertip 'V' (the fingertips are I, II, flat)"), \
        result.output


def test_run_refuses_a_bad_config_before_any_run_exists(prefect_api, tmp_path: Path):
    runs_root = tmp_path / "runs"
    bad = tmp_path / "run.yaml"
    bad.write_text("design: {hops: -2}\n")
    for args, says in ((["--config", str(bad)], f"{bad}: design: expected hops"),
                       (["--config", str(tmp_path / "none.yaml")],
                        "no such run configuration file"),
                       # an option given on the command line wins over the file, checked too
                       (["--config", str(bad), "--hops", "-3"], "--hops: design: expected "
                                                               "hops to be a count ≥ 0, got -3")):
        if "--hops" in args:
            bad.write_text("design: {hops: 2}\n")
        result = CliRunner().invoke(app, ["run", "--runs-root", str(runs_root), *args])
        assert result.exit_code == 2, result.output
        lines = result.output.strip().splitlines()
        assert len(lines) == 1 and says in lines[0], result.output
    assert not runs_root.exists() or not list(runs_root.iterdir())


@pytest.mark.slow
def test_the_recorded_configuration_makes_the_same_run_again(pipeline_run: PipelineRun,
                                                             tmp_path: Path):
    """``config show`` of the session's run, then that file through ``design`` and
    ``evaluate`` (the pipeline is exactly those two stages of one configuration) and through
    ``run``: every table identical to the pipeline's (the plans from Prefect's cache: the same
    configuration gives the same cache keys)."""
    shown = CliRunner().invoke(app, ["config", "show", str(pipeline_run.run_dir)])
    assert shown.exit_code == 0, shown.output
    recorded = yaml.safe_load(shown.output)
    assert recorded["benchmark"] == str(pipeline_run.benchmark)
    assert recorded["evaluate"]["robustness_samples"] == FLOW_ROBUSTNESS_SAMPLES
    assert recorded["evaluate"]["planner"] == "paper"
    config = tmp_path / "run.yaml"
    config.write_text(shown.output)
    root = tmp_path / "again"
    result = CliRunner().invoke(app, ["design", "--config", str(config), "--runs-root",
                                             str(root)])
    assert result.exit_code == 0, result.output
    (staged,) = list(root.glob("run-*"))
    result = CliRunner().invoke(app, ["evaluate", str(staged), "--config", str(config)])
    # the session's benchmark has a broken object: the evaluation ends with failed plans
    assert result.exit_code == pipeline_run.exit_code, result.output
    # the same configuration, the same cache keys: the good objects' plans from the cache
    (evaluated,) = flow_runs("evaluate", staged)[:1]
    assert sorted(task_states(evaluated.id, "plan-")) == ["Cached", "Cached", "Failed"]
    result = CliRunner().invoke(app, ["run", "--config", str(config), "--runs-root",
                                      str(tmp_path / "whole")])
    assert result.exit_code == pipeline_run.exit_code, result.output
    (whole,) = list((tmp_path / "whole").glob("run-*"))
    for other in (staged, whole):
        lines = compare(pipeline_run.run_dir, other)
        assert not [line for line in lines if line.startswith("differs")], lines
        assert run_config(runs.read_manifest(other)["config"]) == \
            run_config(runs.read_manifest(pipeline_run.run_dir)["config"])

