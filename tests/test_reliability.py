"""Hostile inputs and faults: each probe of docs/reliability.md and what must hold under it."""

from __future__ import annotations

import errno
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from tests.conftest import PipelineRun
from tipforge import runs, store
from tipforge.catalog import MAX_NAME_CHARS, load_catalog
from tipforge.cli import app
from tipforge.errors import GeometryError, TipforgeError
from tipforge.sampling import sample_surface
from tipforge.shapes import build_mesh, build_shape

TIPFORGE = str(Path(sys.executable).parent / "tipforge")
runner = CliRunner()

#: Nine nested nine-way aliases: 423 bytes that expand to 9⁹ strings.
YAML_BOMB = "catalog: bomb\nobjects:\n  - name: x\n    description: &a0 [lol]\n" + "".join(
    f"    d{k}: &a{k} [{', '.join([f'*a{k - 1}'] * 9)}]\n" for k in range(1, 10))


def _one_line_error(output: str) -> str:
    lines = [line for line in output.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("tipforge: error: "), output[-3000:]
    assert "Traceback" not in output
    return lines[0]


def _bounded(args: list[str], cwd: Path, seconds: int = 60, memory: int = 2 << 30
             ) -> subprocess.CompletedProcess[str]:
    """The command in a subprocess limited to ``memory`` bytes of address space and
    ``seconds`` of wall time: a probe that would hang or balloon fails the test instead."""
    import resource

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))

    return subprocess.run([TIPFORGE, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=seconds, preexec_fn=limit)


@pytest.mark.slow
def test_yaml_bomb_is_refused_at_once_in_bounded_memory(tmp_path):
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(YAML_BOMB)
    assert len(YAML_BOMB) < 600
    check = _bounded(["catalog", "check", str(bomb)], tmp_path)
    assert check.returncode == 2
    line = _one_line_error(check.stdout + check.stderr)
    assert str(bomb) in line and "line 4" in line and "anchors and aliases" in line
    run = _bounded(["run", "--runs-root", str(tmp_path / "runs"), "--benchmark", str(bomb)],
                   tmp_path)
    assert run.returncode == 2
    _one_line_error(run.stdout + run.stderr)
    assert not (tmp_path / "runs").exists() or not list((tmp_path / "runs").iterdir())


def test_duplicate_keys_are_refused_naming_file_and_line(tmp_path):
    cat = tmp_path / "dup.yaml"
    cat.write_text("catalog: d\nobjects:\n  - name: x\n    name: y\n"
                   "    shape: {type: sphere, radius: 0.02}\n")
    result = runner.invoke(app, ["catalog", "check", str(cat)])
    assert result.exit_code == 2
    line = _one_line_error(result.output)
    assert "duplicate key" in line and "'name'" in line and "line 4" in line


@pytest.mark.parametrize(("name", "ok"), [
    ("x" * 300, False),                 # longer than any name a person reads
    ("把手" * 18, True),                # 36 CJK characters: 108 bytes in UTF-8, fine
    ("a\nb", False),                    # a control character would break one-line messages
    (" padded", False),
])
def test_object_name_rules(tmp_path, name, ok):
    cat = tmp_path / "names.yaml"  # a JSON string is a YAML double-quoted scalar
    cat.write_text(f"catalog: n\nobjects:\n  - name: {json.dumps(name, ensure_ascii=False)}\n"
                   "    shape: {type: sphere, radius: 0.02}\n", encoding="utf-8")
    result = runner.invoke(app, ["catalog", "check", str(cat)])
    if ok:
        assert result.exit_code == 0, result.output
        assert load_catalog(cat).names == (name,)
    else:
        assert result.exit_code == 2
        line = _one_line_error(result.output)
        assert "objects[0].name" in line and len(line) < 400
    assert (len(name) <= MAX_NAME_CHARS) or not ok


def test_file_keys_are_bounded_and_never_shared(tmp_path):
    names = ["x" * 300, "x" * 299 + "y", "把手" * 18, "把手" * 17 + "杯", "a/b", "a_b", "..", ""]
    keys = [store.file_key(n) for n in names]
    assert len(set(keys)) == len(keys)
    assert all(len(k) <= store.FILE_KEY_TEXT + 11 and "/" not in k and k[0] != "." for k in keys)
    for n in names[:4]:  # a plan part of each writes under the file system's 255-byte limit
        path = store.write_table(tmp_path, f"plans__{store.part_key(n, 'I-II')}",
                                 store.rows_table("plans", []), schema="plans")
        assert path.is_file() and len(path.name.encode()) < 255


def test_non_finite_vertices_name_the_object(tmp_path):
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\n"
                                      "f 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    cat = tmp_path / "c.yaml"
    cat.write_text("catalog: c\nobjects:\n  - name: scan-7\n    mesh: {path: nan.obj}\n")
    with pytest.raises(GeometryError, match=r"object 'scan-7'.*1 of 4 vertices .*non-finite"):
        build_mesh(load_catalog(cat).objects[0])
    result = runner.invoke(app, ["catalog", "check", str(cat)])
    assert result.exit_code == 2 and "scan-7" in _one_line_error(result.output)


def test_a_kilometre_object_is_a_clear_error_not_an_allocation():
    mesh = build_shape({"type": "box", "extents": [1000.0, 1000.0, 1000.0]})
    with pytest.raises(GeometryError, match=r"is the mesh's scale right"):
        sample_surface(mesh, rng=0)
    assert len(sample_surface(build_shape({"type": "box", "extents": [0.1, 0.1, 0.1]}),
                              rng=0).points) > 1000


def test_a_run_whose_process_is_gone_reads_as_interrupted(tmp_path):
    run = runs.new_run_dir(tmp_path)
    runs.begin_stage(run, "design", {"seed": 1}, {})
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    manifest = runs.read_manifest(run, settle=False)
    manifest["owner"] = {**manifest["owner"], "pid": gone.pid, "started": 1.0}
    runs.write_manifest(run, manifest)
    (run / "parts").mkdir()
    left = [run / ".report.html.k2j3.tmp", run / "parts" / ".plans__x.parquet.abc.tmp"]
    for f in left:  # what a writer killed mid-write leaves
        f.write_text("partial")
    assert runs.read_manifest(run)["status"] == "interrupted"
    assert not any(f.exists() for f in left)
    assert runs.read_manifest(run, settle=False)["status"] == "interrupted"  # recorded
    live = runs.new_run_dir(tmp_path)
    runs.begin_stage(live, "design", {"seed": 1}, {})  # this process: still running
    assert runs.read_manifest(live)["status"] == "running"


@pytest.mark.slow
def test_disk_full_is_one_line_and_keeps_what_is_stored(pipeline_run: PipelineRun, tmp_path,
                                                        monkeypatch):
    run = tmp_path / pipeline_run.run_dir.name
    shutil.copytree(pipeline_run.run_dir, run)
    before = (run / "report.html").read_bytes()
    real = Path.write_text

    def full(self: Path, *args, **kwargs):
        if self.name.endswith(".tmp"):
            real(self, "partial", encoding="utf-8")
            raise OSError(errno.ENOSPC, "No space left on device", str(self))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full)
    result = runner.invoke(app, ["report", str(run)])
    assert result.exit_code == 1
    line = _one_line_error(result.output)
    assert "No space left on device" in line
    assert (run / "report.html").read_bytes() == before
    assert not list(run.rglob("*.tmp")) and not list(tmp_path.glob("*.tmp"))


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["truncated", "random bytes", "empty", "another table"])
def test_corrupt_tables_are_one_line_naming_the_file(pipeline_run: PipelineRun, tmp_path,
                                                     damage):
    run = tmp_path / pipeline_run.run_dir.name
    shutil.copytree(pipeline_run.run_dir, run)
    target = run / "plans.parquet"
    data = target.read_bytes()
    if damage == "truncated":
        target.write_bytes(data[: len(data) // 2])
    elif damage == "random bytes":
        target.write_bytes(np.random.default_rng(0).bytes(len(data)))
    elif damage == "empty":
        target.write_bytes(b"")
    else:
        shutil.copy(run / "elbow.parquet", target)
    result = runner.invoke(app, ["report", str(run)])
    assert result.exit_code == 2
    line = _one_line_error(result.output)
    assert str(target) in line
    if damage == "another table":
        assert "plans" in line and pq.read_table(target).num_rows > 0


def test_store_errors_are_tipforge_errors():
    assert issubclass(store.StoreError, TipforgeError)


def test_an_object_wider_than_the_gripper_is_not_planned(tmp_path):
    from tipforge import designing, evaluation
    from tipforge.fingertip import flat
    from tipforge.gripper import width_lower_bound

    box = build_shape({"type": "box", "extents": [0.15, 0.2, 0.3]})
    assert width_lower_bound(box) == pytest.approx(0.15)  # exact for a box: its ball touches
    torus = build_shape({"type": "torus", "major_radius": 0.2, "minor_radius": 0.01,
                         "sections": 32})
    assert width_lower_bound(torus) is None  # not convex: its thin tube may be grasped
    params = designing.DesignParams()
    store.write_table(tmp_path, "fingertips", store.rows_table(
        "fingertips", [store.fingertip_row("flat", None, flat(params.tip), 0)]))
    cat = tmp_path / "big.yaml"
    cat.write_text("catalog: big\nobjects:\n  - name: crate\n"
                   "    shape: {type: box, extents: [0.15, 0.2, 0.3]}\n")
    obj = load_catalog(cat).objects[0]
    ev = evaluation.evaluate_params(pairs=["flat-flat"])
    tables = evaluation.plan_tables(tmp_path / "fingertips.parquet", obj, ("flat", "flat"), ev)
    (row,) = tables["plans"].to_pylist()
    assert row["status"] == "too large" and not row["feasible"]
    assert "at least 150.0 mm > 97.7 mm" in row["message"]
    cat_check = runner.invoke(app, ["catalog", "check", str(cat)])
    assert cat_check.exit_code == 0 and "crate" in cat_check.output
    assert "too large for gripper" in cat_check.output


@pytest.mark.slow
def test_two_processes_building_the_index_never_clash(tmp_path):
    """Two writers of runs/index.html at once, 60 times each: every write lands whole, no
    temporary file is left, and neither process sees an error."""
    run = runs.new_run_dir(tmp_path)
    runs.begin_stage(run, "design", {"seed": 1}, {})
    script = ("import sys\nfrom reports import build_index\n"
              "for _ in range(60):\n    build_index(sys.argv[1])\n")
    procs = [subprocess.Popen([sys.executable, "-c", script, str(tmp_path)],
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    errors = [p.communicate(timeout=300)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errors
    text = (tmp_path / "index.html").read_text(encoding="utf-8")
    assert text.rstrip().endswith("</html>") and run.name in text
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*.tmp"))
