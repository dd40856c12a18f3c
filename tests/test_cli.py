from __future__ import annotations

from typer.testing import CliRunner

from tipforge import store
from tipforge.cli import app

runner = CliRunner()


SMALL_BENCHMARK = """
catalog: small
objects:
  - name: hexagon
    shape: {type: prism, radius: 0.025, height: 0.06, sides: 6}
  - name: pill
    shape: {type: capsule, radius: 0.018, height: 0.04}
  - name: broken
    mesh: {path: broken.stl}
"""


def test_run_writes_areas_and_differences(tmp_path):
    cat = tmp_path / "cat"
    cat.mkdir()
    (cat / "small.yaml").write_text(SMALL_BENCHMARK)
    (cat / "broken.stl").write_text("not a mesh at all")
    runs = tmp_path / "runs"
    result = runner.invoke(app, ["run", "--runs-root", str(runs), "--benchmark",
                                 str(cat / "small.yaml")])
    assert result.exit_code == 0, result.output
    (run_dir,) = [p for p in runs.iterdir() if p.is_dir()]
    assert (runs / "index.html").is_file()
    assert f"output: {run_dir}" in result.output
    areas = store.read_table(run_dir, "contact_areas")
    diffs = store.read_table(run_dir, "differences")
    assert areas.num_rows == 12 and diffs.num_rows == 12 * 11
    assert store.read_table(run_dir, "primitives").num_rows == 12
    assert "contact primitives: K = 3" in result.output
    tips = store.read_table(run_dir, "fingertips").to_pylist()
    assert [t["fingertip"] for t in tips] == ["I", "II", "III", "flat"]
    assert all(t["converged"] for t in tips)
    res = store.read_table(run_dir, "design_residuals").to_pandas()
    assert len(res) == 24  # every area against its fingertip and against the flat one
    mean = res.groupby(res.fingertip == "flat").rms_mm.mean()
    assert mean[False] < mean[True] / 3  # designed fingertips fit their areas far better
    for name in ("I", "II", "III", "flat"):
        assert (run_dir / "fingertips" / f"{name}.stl").stat().st_size > 1000
        assert (run_dir / "fingertips" / f"{name}.3mf").is_file()
    plans = store.read_table(run_dir, "plans").to_pandas()
    assert len(plans) == 3 * 7  # every object × (6 designed pairs + flat)
    assert set(plans[plans.object == "broken"].status) == {"failed"}
    assert "object 'broken'" in plans[plans.object == "broken"].message.iloc[0]
    good = plans[plans.object != "broken"]
    assert (good.status == "ok").all()
    assert store.read_table(run_dir, "plan_points").num_rows > 0
    stab = store.read_table(run_dir, "stability").to_pandas()
    assert len(stab) == 6 * len(good)  # six pull directions per feasible grasp
    rob = store.read_table(run_dir, "robustness").to_pandas()
    assert len(rob) == len(good) and rob.success.between(0, 1).all()
    assert "beats flat-flat" in result.output
    manifest = store.read_manifest(run_dir)
    assert manifest["parameters"]["design"]["seed"] == manifest["seed"]
    assert len(manifest["catalogs"]["training"]["sha256"]) == 64


def test_catalog_check_and_bad_catalog(tmp_path):
    ok = runner.invoke(app, ["catalog", "check"])
    assert ok.exit_code == 0, ok.output
    bad = tmp_path / "bad.yaml"
    bad.write_text("catalog: x\nobjects:\n  - name: a\n    shape: {type: box, extents: [1, 1]}\n")
    result = runner.invoke(app, ["catalog", "check", str(bad)])
    assert result.exit_code == 2
    assert "expected a list of 3 numbers" in result.output
    assert "Traceback" not in result.output


def test_help_everywhere():
    for args in (["--help"], ["run", "--help"], ["catalog", "--help"],
                 ["catalog", "check", "--help"]):
        result = runner.invoke(app, args)
        assert result.exit_code == 0 and "Usage" in result.output


def test_core_and_cli_import_without_prefect():
    import subprocess
    import sys

    code = ("import sys, tipforge, tipforge.cli, tipforge.stages, tipforge.store; "
            "assert not [m for m in sys.modules if m.startswith('prefect')], 'prefect loaded'")
    subprocess.run([sys.executable, "-c", code], check=True)
