"""Hostile inputs and faults: each probe of docs/reliability.md and what must hold under it."""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import duckdb
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from cli import app
from tests.conftest import PipelineRun
from tipforge.app import plan_parts, runs, store
from tipforge.catalog import MAX_NAME_CHARS, load_catalog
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
    empty = {t: store.rows_table(t, []) for t in store.PLAN_TABLES}
    for n in names[:4]:  # a plan part of each, on a benchmark of each name, writes under the
        # file system's 255-byte limit (the benchmark's folder, then the object's files)
        plan_parts.write_plan_parts(tmp_path, n, "I-II", empty, benchmark=n)
    files = list((tmp_path / "parts").glob("**/*.parquet"))
    assert len(files) == 4 * len(store.PLAN_TABLES)
    assert all(len(part.encode()) < 255 for f in files for part in f.relative_to(tmp_path).parts)
    assert plan_parts.finished_plans(tmp_path) == {plan_parts.part_key(n, "I-II", n)
                                                   for n in names[:4]}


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


def _owned_by_a_gone_process(run: Path) -> None:
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    manifest = runs.read_manifest(run, settle=False)
    manifest["owner"] = {**manifest["owner"], "pid": gone.pid, "started": 1.0}
    runs.write_manifest(run, manifest)


def test_stage_statuses_are_true_after_a_kill_and_a_resume(tmp_path):
    run = runs.new_run_dir(tmp_path)
    runs.begin_stage(run, "design", {}, {})
    runs.end_stage(run, "design", "completed", final=False)
    runs.begin_stage(run, "evaluate", {}, {})
    _owned_by_a_gone_process(run)  # killed while evaluating
    killed = runs.read_manifest(run)
    assert killed["status"] == "interrupted"
    assert [s["status"] for s in killed["stages"]] == ["completed", "interrupted"]
    runs.begin_stage(run, "evaluate", {}, {})  # the resume
    runs.end_stage(run, "evaluate", "completed")
    done = runs.read_manifest(run)
    assert done["status"] == "completed"
    assert [(s["stage"], s["status"]) for s in done["stages"]] == [
        ("design", "completed"), ("evaluate", "interrupted"), ("evaluate", "completed")]
    # a stage left running by a gone process is settled by the next stage that begins, even
    # where nothing read the run in between
    runs.begin_stage(run, "evaluate", {}, {})
    _owned_by_a_gone_process(run)
    runs.begin_stage(run, "evaluate", {}, {})
    runs.end_stage(run, "evaluate", "completed")
    statuses = [s["status"] for s in runs.read_manifest(run)["stages"]]
    assert "running" not in statuses and statuses[-2:] == ["interrupted", "completed"]


def test_a_killed_optional_check_keeps_the_runs_outcome(tmp_path):
    """`kill -9` of `tipforge physics` on a completed run: the check's own stage reads
    interrupted, the run stays completed, and a later check that succeeds keeps it so."""
    run = runs.new_run_dir(tmp_path)
    runs.begin_stage(run, "evaluate", {}, {})
    runs.end_stage(run, "evaluate", "completed")
    runs.begin_stage(run, "physics", {}, {}, optional=True)
    _owned_by_a_gone_process(run)
    after_kill = runs.read_manifest(run)
    assert after_kill["status"] == "completed"
    assert after_kill["stages"][-1]["status"] == "interrupted"
    runs.begin_stage(run, "physics", {}, {}, optional=True)
    runs.end_stage(run, "physics", "completed", final=False, restore=True)
    again = runs.read_manifest(run)
    assert again["status"] == "completed"
    assert [s["status"] for s in again["stages"]] == ["completed", "interrupted", "completed"]
    # a non-optional stage killed on the same run does interrupt it
    runs.begin_stage(run, "evaluate", {}, {})
    _owned_by_a_gone_process(run)
    assert runs.read_manifest(run)["status"] == "interrupted"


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
            # as os.write says it: errno and message, no file name
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full)
    result = runner.invoke(app, ["report", str(run)])
    assert result.exit_code == 1
    line = _one_line_error(result.output)
    assert "No space left on device writing " in line and str(run) in line
    assert (run / "report.html").read_bytes() == before
    assert not list(run.rglob("*.tmp")) and not list(tmp_path.glob("*.tmp"))


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["truncated", "random bytes", "empty", "another table",
                                    "repeated rows"])
def test_corrupt_tables_are_one_line_naming_the_file(pipeline_run: PipelineRun, tmp_path,
                                                     damage):
    """Each damage of a run's plans table is refused in one line naming the file, and the
    report already written stays as it was; a table whose rows repeat a key (every row twice)
    passes the schema and is refused naming the key."""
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
    elif damage == "another table":
        shutil.copy(run / "elbow.parquet", target)
    else:
        table = pq.read_table(target)
        pq.write_table(pa.concat_tables([table, table]), target)
    report = (run / "report.html").read_bytes()
    result = runner.invoke(app, ["report", str(run)])
    assert result.exit_code == 2
    line = _one_line_error(result.output)
    assert str(target) in line
    assert (run / "report.html").read_bytes() == report
    if damage == "another table":
        assert "plans" in line and pq.read_table(target).num_rows > 0
    if damage == "repeated rows":
        assert "rows repeat the key (benchmark, object, pair)" in line and "(2 rows)" in line


def test_store_errors_are_tipforge_errors():
    assert issubclass(store.StoreError, TipforgeError)


def test_an_object_wider_than_the_gripper_is_not_planned(tmp_path):
    from tipforge.app import designing, evaluation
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
    tables = evaluation.plan_tables(store.load_designs(tmp_path / "fingertips.parquet"), obj,
                                    ("flat", "flat"), ev)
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


def test_a_pair_given_twice_is_planned_once():
    from tipforge.app.evaluation import evaluate_params

    assert evaluate_params(pairs=["I-I", "flat-flat", "I-I"]).pairs == (
        ("I", "I"), ("flat", "flat"))


def test_a_gripper_file_without_its_name_says_which_key_is_missing(tmp_path):
    from tipforge.gripper import GripperError, load_gripper

    f = tmp_path / "g.yaml"
    f.write_text("opening_max: 0.08\n")
    with pytest.raises(GripperError, match="expected a 'gripper' key naming the gripper, got "
                                           "keys opening_max"):
        load_gripper(f)


@pytest.mark.parametrize(("field", "value", "expected"), [
    ("catalog", '"x\\e]0;owned\\a"', "catalog: expected a name without control characters"),
    ("description", '"fine\\e[31m red"', "description: expected a description without control "
                                        "characters, got U+001B"),
    ("name", '"gpj\\u202Eexe"', "expected a name without bidirectional or invisible characters, "
                              "got U+202E"),
    ("name", '"box\\u200B"', "got U+200B"),
    # Unicode's Default_Ignorable_Code_Point and format characters, not a hand list: LRM, RLM,
    # ALM, the soft hyphen, the Mongolian vowel separator, U+FFF9, the combining grapheme joiner
    *[("name", f'"cu{esc}be"', f"got U+{esc[2:].upper()}")
      for esc in ("\\u200e", "\\u200f", "\\u061c", "\\u00ad", "\\u180e", "\\ufff9",
                  "\\u034f")],
])
def test_escapes_and_hidden_characters_in_a_catalog_are_refused(tmp_path, field, value,
                                                                expected):
    top = {"catalog": "c", "description": '"d"', "name": "box"}
    top[field] = value
    f = tmp_path / "c.yaml"
    f.write_text(f"catalog: {top['catalog']}\ndescription: {top['description']}\nobjects:\n"
                 f"  - name: {top['name']}\n    shape: {{type: box, extents: [0.04, 0.04, "
                 f"0.04]}}\n")
    result = CliRunner().invoke(app, ["catalog", "check", str(f)])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], result.output
    assert "\x1b" not in result.output and "\u202e" not in result.output


def test_joiners_that_scripts_need_stay_allowed(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text('catalog: c\ndescription: "two\\nlines"\nobjects:\n  - name: "می\u200cخواهم '
                 '👩\u200d🔧"\n    shape: {type: box, extents: [0.04, 0.04, 0.04]}\n',
                 encoding="utf-8")
    result = CliRunner().invoke(app, ["catalog", "check", str(f)])
    assert result.exit_code == 0, result.output


def test_a_runs_root_that_is_a_file_is_one_line_and_makes_nothing(prefect_api, tmp_path):
    f = tmp_path / "runs"
    f.write_text("a file")
    for root in (str(f), f.as_uri(), str(f / "deeper")):
        result = runner.invoke(app, ["design", "--runs-root", root])
        assert result.exit_code == 2, result.output
        line = _one_line_error(result.output)
        assert "expected a directory" in line and str(f) in line
    assert f.read_text() == "a file"


def test_runs_root_urls_mean_what_rfc_8089_says_or_are_one_line(prefect_api, tmp_path,
                                                                 monkeypatch):
    """file:// URLs as RFC 8089 reads them: percent-escapes decoded, ``localhost`` is this
    machine, another host is refused (it was written to ./otherhost/...); a root where no
    directory can be made (under /proc, a 300-character name) is one line, exit 2, not a
    traceback; nothing is made anywhere."""
    monkeypatch.chdir(tmp_path)
    assert store.resolve_root((tmp_path / "a b").as_uri()) == tmp_path / "a b"
    assert store.resolve_root(f"file://localhost{tmp_path}/r%C3%A9") == tmp_path / "ré"
    assert store.resolve_root("runs") == Path("runs")
    for root, says in ((f"file://otherhost{tmp_path}/x", "a file:// URL of another host "
                                                          "('otherhost') is not supported"),
                       ("s3://bucket/runs", "the s3:// file system is not supported"),
                       (f"file://{tmp_path}/x?y=1", "without '?' or '#' parts"),
                       ("file:///proc/runs", "no run directory can be made there (No such "
                                             "file or directory)"),
                       (str(tmp_path / ("r" * 300)), "(File name too long)")):
        result = runner.invoke(app, ["design", "--runs-root", root, "--hops", "0"])
        assert result.exit_code == 2, result.output
        assert says in _one_line_error(result.output)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_the_environment_refusing_a_write_is_one_line(prefect_api, tmp_path, monkeypatch):
    """A read-only file system or a forbidden place: what and where in one line, exit 1 (as
    root no permission can be taken away, so the refusal is injected where files are made)."""
    real = Path.mkdir

    def read_only(self: Path, *args, **kwargs):
        if "runs" in self.parts:
            raise OSError(errno.EROFS, "Read-only file system", str(self))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "mkdir", read_only)
    result = runner.invoke(app, ["design", "--runs-root", str(tmp_path / "runs")])
    assert result.exit_code == 1, result.output
    line = _one_line_error(result.output)
    assert "Read-only file system:" in line and str(tmp_path / "runs") in line


def test_export_into_a_file_is_one_line(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "fingertips.parquet").write_bytes(b"")
    out = tmp_path / "out.stl"
    out.write_text("keep")
    for target in (out, out / "below"):  # the file itself, or a directory to make below it
        result = runner.invoke(app, ["export", str(run), "--out", str(target)])
        assert result.exit_code == 2, result.output
        assert f"expected a directory, but {out} is a file" in _one_line_error(result.output)
    assert out.read_text() == "keep"


@pytest.mark.parametrize("renamed", ["../../../../escaped/EVIL", "/escaped/ABSEVIL", "II"])
def test_export_never_writes_outside_out_whatever_the_table_names(tmp_path, renamed):
    """A fingertip renamed in fingertips.parquet (a path that climbs out, an absolute path, or
    another primitive's name) is refused in one line naming the table and the name, exit 2,
    and nothing is written anywhere: names read back from a table become file names."""
    from tipforge.app import designing
    from tipforge.fingertip import flat

    params = designing.DesignParams()
    run = tmp_path / "run"
    store.write_table(run, "fingertips", store.rows_table("fingertips", [
        store.fingertip_row("I", 0, flat(params.tip), 0),
        store.fingertip_row("flat", None, flat(params.tip), 0)]))
    table = pq.read_table(run / "fingertips.parquet")
    names = table.column("fingertip").to_pylist()
    pq.write_table(table.set_column(0, "fingertip", pa.array([renamed, names[1]])),
                   run / "fingertips.parquet")
    out = tmp_path / "out"
    result = runner.invoke(app, ["export", str(run), "--out", str(out)])
    assert result.exit_code == 2, result.output
    line = _one_line_error(result.output)
    assert "fingertips.parquet" in line and repr(renamed) in line and "'I'" in line
    assert not out.exists() and not (tmp_path / "escaped").exists()
    assert not Path("/escaped").exists()


def test_a_report_never_writes_over_an_index_it_did_not_write(tmp_path):
    from reports import build_index
    from reports.build import ForeignIndexError

    root = tmp_path / "mine"
    root.mkdir()
    theirs = root / "index.html"
    theirs.write_text("<html>the user's own page</html>")
    with pytest.raises(ForeignIndexError, match="was not written by tipforge"):
        build_index(root)
    assert theirs.read_text() == "<html>the user's own page</html>"
    other = tmp_path / "runs"
    other.mkdir()
    first = build_index(other).read_text()
    assert build_index(other).read_text() == first  # its own index it writes again


@pytest.mark.parametrize(("line", "expected"), [
    ("palm_length: 20.0", "expected palm_length > 0 metres and ≤ 0.5"),
    ("blade_reach: 1.0e+9", "expected blade_reach > 0 metres and ≤ 0.5"),
    ("blade_width: " + "9" * 400, "got an integer of 400 digits"),
    # an exponent without its sign is a number (YAML 1.2; PyYAML's 1.1 read it as text)
    ("clearance: 1.0e9", "expected clearance ≥ 0 metres and ≤ 0.5 (gripper.MAX_GRIPPER_LENGTH), "
                         "got 1000000000.0"),
    ("clearance: ten mm", "got the text 'ten mm'"),
    ("opening_max: 97.7", "gripper files are in metres (millimetres?)"),
])
def test_implausible_gripper_sizes_are_one_line_before_any_work(prefect_api, tmp_path, line,
                                                                 expected):
    g = tmp_path / "g.yaml"
    g.write_text(f"gripper: g\n{line}\n")
    runs_root = tmp_path / "runs"
    result = runner.invoke(app, ["run", "--gripper", str(g), "--runs-root", str(runs_root)])
    assert result.exit_code == 2, result.output
    assert expected in _one_line_error(result.output)
    assert not runs_root.exists() or not list(runs_root.iterdir())


@pytest.mark.slow
@pytest.mark.parametrize(("what", "command"), [("closed port", "run"), ("not prefect", "serve")])
def test_an_api_url_with_no_prefect_behind_it_is_one_line_before_any_run(tmp_path, what,
                                                                         command):
    """PREFECT_API_URL at a closed port, or at a web server that is not Prefect: `run` and
    `serve` say so in one line, exit 2, and `run` makes no run directory."""
    import http.server
    import threading

    from tests.conftest import free_port

    server = None
    if what == "closed port":
        url = f"http://127.0.0.1:{free_port()}/api"
    else:
        server = http.server.ThreadingHTTPServer(("127.0.0.1", 0),
                                                 http.server.SimpleHTTPRequestHandler)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        url = f"http://127.0.0.1:{server.server_address[1]}/api"
    env = {**os.environ, "PREFECT_API_URL": url}
    try:
        args = {"run": ["run", "--runs-root", str(tmp_path / "runs")], "serve": ["serve"]}
        result = subprocess.run([sys.executable, "-m", "cli", *args[command]], env=env,
                                capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert result.returncode == 2, result.stdout + result.stderr
        line = _one_line_error(result.stdout + result.stderr)
        assert f"PREFECT_API_URL={url}: no Prefect API answers there" in line
        assert not (tmp_path / "runs").exists()
    finally:
        if server is not None:
            server.shutdown()


@pytest.mark.parametrize("given", ["soon", "nan", "0", "14", "1e9", "-30"])
def test_the_api_watchs_patience_outside_its_range_is_one_line(monkeypatch, given):
    """TIPFORGE_API_PATIENCE_S must be seconds within API_PATIENCE_RANGE: anything else is
    refused by the check every command makes before any work, naming the variable and the
    value; unset, the documented default; within the range, the given seconds."""
    from flows.runtime import (
        API_GONE_AFTER_S,
        API_PATIENCE_VARIABLE,
        ApiWatch,
        api_patience,
        check_api_reachable,
    )
    from tipforge.errors import TipforgeError

    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    monkeypatch.delenv(API_PATIENCE_VARIABLE, raising=False)
    assert api_patience() == API_GONE_AFTER_S
    monkeypatch.setenv(API_PATIENCE_VARIABLE, "15.5")
    assert ApiWatch().patience == 15.5
    monkeypatch.setenv(API_PATIENCE_VARIABLE, given)
    with pytest.raises(TipforgeError, match=rf"^{API_PATIENCE_VARIABLE}: expected seconds "
                                            rf"from 15 to 86400, got '{re.escape(given)}'$"):
        check_api_reachable()


@pytest.mark.slow
def test_the_command_creates_prefects_database_before_it_starts_a_server(tmp_path, monkeypatch):
    """A fresh PREFECT_HOME: the database is migrated first, outside the server's start-up
    timeout; a home whose database cannot be made is one line naming it."""
    from flows.runtime import prepare_database
    from tipforge.errors import EnvironmentFault

    home = tmp_path / "home"
    monkeypatch.setenv("PREFECT_HOME", str(home))
    monkeypatch.delenv("PREFECT_API_DATABASE_CONNECTION_URL", raising=False)
    prepare_database()
    made = (home / "prefect.db").stat().st_mtime_ns
    prepare_database()  # once per home
    assert (home / "prefect.db").stat().st_mtime_ns == made
    blocked = tmp_path / "a-file"
    blocked.write_text("not a directory")
    monkeypatch.setenv("PREFECT_HOME", str(blocked / "home"))
    with pytest.raises(EnvironmentFault, match="could not be created"):
        prepare_database()


# --- a run evaluated on several benchmark catalogs keeps each one's rows ----------------------

def _plan_tables(obj: str, pair: str) -> dict[str, pa.Table]:
    a, b = pair.split("-")
    row = {**store.plan_row(obj, pair, a, b, None, 1, status="infeasible"), "run_id": "r"}
    return {"plans": store.rows_table("plans", [row]),
            "plan_points": store.rows_table("plan_points", []),
            "stability": store.rows_table("stability", [{
                "object": obj, "pair": pair, "direction": "+X", "break_force": 1.0,
                "capped": 1.0, "grip_force": 20.0, "mu": 0.5}]),
            "robustness": store.rows_table("robustness", [])}


def _evaluate(run, benchmark: str, jobs: list[tuple[str, str]]) -> None:
    for obj, pair in jobs:
        plan_parts.write_plan_parts(run, obj, pair, _plan_tables(obj, pair), benchmark)
    plan_parts.merge_plans(run, [plan_parts.part_key(o, p, benchmark) for o, p in jobs], benchmark)


def test_a_second_benchmark_keeps_the_first_ones_rows(tmp_path):
    from tipforge.app.runview import RunView

    run = tmp_path / "run"
    _evaluate(run, "mine", [("cup", "I-I"), ("cup", "flat-flat"), ("bolt", "I-I")])
    _evaluate(run, "ycb", [("mug", "I-I"), ("cup", "I-I")])  # the same object name elsewhere
    plans = duckdb.sql(f"select benchmark, object, pair from '{run / 'plans.parquet'}' "
                       f"order by all").fetchall()
    assert plans == [("mine", "bolt", "I-I"), ("mine", "cup", "I-I"),
                     ("mine", "cup", "flat-flat"), ("ycb", "cup", "I-I"), ("ycb", "mug", "I-I")]
    stab = store.read_table(run, "stability").to_pandas()
    assert sorted(stab.benchmark) == ["mine", "mine", "mine", "ycb", "ycb"]
    # evaluating "mine" again on one pair replaces its rows only
    _evaluate(run, "mine", [("cup", "I-I")])
    got = store.read_table(run, "plans").to_pandas()
    assert sorted(zip(got.benchmark, got.object, got.pair, strict=True)) == [
        ("mine", "cup", "I-I"), ("ycb", "cup", "I-I"), ("ycb", "mug", "I-I")]
    # a reader of one evaluation sees its rows
    (run / "manifest.json").write_text(json.dumps(
        {"run_id": "run", "catalogs": {"benchmark": {"name": "ycb"}}, "stages": []}))
    assert sorted(RunView.load(run).table("plans").column("object").to_pylist()) == ["cup",
                                                                                  "mug"]
    assert RunView.load(run, "mine").table("plans").column("object").to_pylist() == ["cup"]
    assert len(RunView.load(run, "none").table("plans")) == 0


def test_rows_from_before_the_benchmark_column_keep_their_catalog(tmp_path):
    """A run written before tables named their benchmark, then evaluated on another catalog
    (the evaluation names the old rows first, from the manifest, before it begins: killed or
    not, it cannot take them for its own)."""
    from tipforge.app.runview import BENCHMARK_TABLES

    run = tmp_path / "run"
    run.mkdir()
    old = store.rows_table("plans", [{**store.plan_row("cup", "I-I", "I", "I", None, 1,
                                                       status="infeasible"), "run_id": "r"}])
    old = old.drop_columns(["benchmark"])
    pq.write_table(old, run / "plans.parquet")  # a table written before the column existed
    for t in store.PLAN_TABLES[1:]:
        pq.write_table(store.rows_table(t, []).drop_columns(["benchmark"]),
                       run / f"{t}.parquet")
    assert store.read_table(run, "plans").column("benchmark").null_count == 1
    plan_parts.name_unnamed_rows(run, BENCHMARK_TABLES, "shipped")
    assert store.read_table(run, "plans").column("benchmark").to_pylist() == ["shipped"]
    _evaluate(run, "ycb", [("mug", "I-I")])
    got = store.read_table(run, "plans").to_pandas()
    assert sorted(zip(got.benchmark, got.object, strict=True)) == [("shipped", "cup"),
                                                                   ("ycb", "mug")]


@pytest.mark.parametrize("content", [b"catalog: x\x00\n", b"catalog: \xff\n",
                                     bytes(range(256)) * 2])
def test_a_binary_or_non_utf8_yaml_file_is_one_line(tmp_path, content):
    """A NUL byte, a byte that is not UTF-8, random bytes: one line naming the file, exit 2
    (PyYAML's reader raised its own error, outside the checks, a traceback)."""
    f = tmp_path / "c.yaml"
    f.write_bytes(content)
    for args in (["catalog", "check", str(f)], ["config", "check", str(f)]):
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 2, result.output
        line = _one_line_error(result.output)
        assert str(f) in line and ("not a UTF-8 text file" in line or "not a text file" in line)


@pytest.mark.parametrize(("args", "says"), [
    (["--cron", "not a cron"], "--cron: expected a cron schedule of five fields such as "
                               "'0 2 * * *', got 'not a cron' (Invalid cron string"),
    (["--cron", "H 2 * * *"], "--cron: expected a cron schedule"),
    (["--evaluate-cron", "0 3 * * 7x"], "--evaluate-cron: expected a cron schedule"),
    (["--evaluate-cron", "0 3 * * *"], "needs the run whose designs it evaluates"),
    (["--evaluate-run-dir", "{missing}"], "expected a run directory with fingertip designs, "
                                          "but {missing}/fingertips.parquet is not there"),
])
def test_serve_refuses_bad_options_first_in_one_line(prefect_api, tmp_path, monkeypatch, args,
                                                    says):
    """`tipforge serve`'s schedules and its evaluate run are checked before any server is
    asked (here none is set: that error would come next), one line, exit 2, nothing made."""
    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    missing = str(tmp_path / "nonexistent")
    args = [a.format(missing=missing) for a in args]
    result = runner.invoke(app, ["serve", *args])
    assert result.exit_code == 2, result.output
    assert says.format(missing=missing) in _one_line_error(result.output)
    assert not (tmp_path / "nonexistent").exists()


def test_a_mesh_whose_faces_all_point_inward_is_turned_outward_and_says_so(tmp_path):
    """A closed mesh file with every face pointing inward (negative volume; was: `catalog
    check` said watertight=True and planning found "0 candidates"): the mesh is turned
    outward where it is built, `catalog check` says so, and the box is planned as a box."""
    import trimesh

    from tipforge.contact import TipShape
    from tipforge.fingertip import flat
    from tipforge.planner import PlannerParams, plan
    from tipforge.shapes import TURNED_OUTWARD

    box = trimesh.creation.box(extents=[0.04, 0.05, 0.06])
    box.invert()
    assert box.volume < 0
    box.export(tmp_path / "inward.stl")
    (tmp_path / "cat.yaml").write_text("catalog: inward\nobjects:\n  - name: inward-box\n"
                                       "    mesh: {path: inward.stl}\n")
    result = runner.invoke(app, ["catalog", "check", str(tmp_path / "cat.yaml")])
    assert result.exit_code == 0, result.output
    assert "inward-box: 12 faces" in result.output
    assert "faces turned outward (every face in the file points inward)" in result.output
    mesh = build_mesh(load_catalog(tmp_path / "cat.yaml").objects[0])
    assert mesh.metadata[TURNED_OUTWARD] and mesh.volume == pytest.approx(1.2e-4)
    outward = np.einsum("ij,ij->i", mesh.face_normals, mesh.triangles_center - mesh.centroid)
    assert (outward > 0).all()
    tip = flat(TipShape())
    assert plan(mesh, tip, tip, PlannerParams.paper(iterations=9), rng=0).feasible
    # an outward mesh file is left as it is
    trimesh.creation.box(extents=[0.04, 0.05, 0.06]).export(tmp_path / "inward.stl")
    assert TURNED_OUTWARD not in build_mesh(load_catalog(tmp_path / "cat.yaml").objects[0]
                                            ).metadata


@pytest.mark.slow
def test_a_second_command_on_a_run_in_use_is_refused_and_a_killed_holder_keeps_no_lock(
        designs: Path, tmp_path):
    """Two commands on one run directory at once (was: both planned everything, the manifest
    kept a `running` stage inside a `completed` run): while one holds the run, `evaluate` is
    refused in one line, exit 2, before any server or stage, and the manifest is unchanged;
    `kill -9` of the holder leaves no lock (the kernel's flock on the directory), so the next
    command may take the run."""
    import signal
    import time

    run = tmp_path / designs.name
    shutil.copytree(designs, run)
    before = (run / "manifest.json").read_bytes()
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from tipforge.app.runs import held\n"
        f"with held({str(run)!r}):\n    print('held', flush=True); time.sleep(600)")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        result = runner.invoke(app, ["evaluate", str(run), "--planner", "paper"])
        assert result.exit_code == 2, result.output
        *_, line = result.output.strip().splitlines()  # after the command's own first line
        assert line.startswith("tipforge: error: ") and "Traceback" not in result.output
        assert f"run directory {run} is in use by another tipforge command" in line
        assert (run / "manifest.json").read_bytes() == before
        with pytest.raises(runs.RunInUseError):
            with runs.held(run):
                pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=30)
    deadline = time.monotonic() + 10
    while True:  # the kernel drops the lock with the holder's last descriptor
        try:
            with runs.held(run):
                break
        except runs.RunInUseError:
            assert time.monotonic() < deadline
            time.sleep(0.1)
    assert sorted(p.name for p in run.iterdir()) == sorted(p.name for p in designs.iterdir())


@pytest.mark.slow
def test_a_damaged_sibling_run_is_listed_with_why_and_changes_no_other_run(
        pipeline_run: PipelineRun, tmp_path):
    """The runs index reads every run in the root: a sibling whose plans table has every row
    twice, or whose manifest is nested 200 000 levels deep (was: `tipforge report` of any
    other run exited 1 with a ValueError or a RecursionError), is listed in the index with
    why, and the report of a healthy run beside it succeeds."""
    root = tmp_path / "runs"
    good, doubled, deep = (root / f"run-2026010{i}-000000" for i in (1, 2, 3))
    for run in (good, doubled, deep):
        shutil.copytree(pipeline_run.run_dir, run)
    before = (good / "report.html").stat().st_mtime_ns
    table = pq.read_table(doubled / "plans.parquet")
    pq.write_table(pa.concat_tables([table, table]), doubled / "plans.parquet")
    (deep / "manifest.json").write_text("[" * 200_000 + "]" * 200_000)
    result = runner.invoke(app, ["report", str(good)])
    assert result.exit_code == 0, result.output
    assert (good / "report.html").stat().st_mtime_ns > before
    index = (root / "index.html").read_text()
    assert "rows repeat the key (benchmark, object, pair)" in index
    assert "nested too deeply to read" in index
    status = runs.read_manifest(pipeline_run.run_dir, settle=False)["status"]
    assert runs.read_manifest(good)["status"] == status  # the report changed no outcome


def test_the_guard_finds_a_server_its_command_left_before_it_was_seen(tmp_path):
    """The guard's fallback (the command killed a moment after it spawned the server, before
    the guard saw it): a Prefect server re-parented out of the dead command's process group is
    found there; one whose parent still lives in that group (a sibling command of the same
    pipeline) is left alone. Fake servers: sleepers whose command line carries the marker."""
    import signal
    import time

    from flows.guard import SERVER_MARKER, _children, _orphaned_servers

    # the marker only in the sleepers' own command lines (reversed in the scripts' text)
    spawn = ("import subprocess, sys, time\n"
             "p = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(120)', "
             f"{SERVER_MARKER[::-1]!r}[::-1]])\n"
             "print(p.pid, flush=True)\ntime.sleep(120)\n")
    # a shell's pipeline: one process group holding two commands, each with its server
    group = ("import subprocess, sys\n"
             f"cmds = [subprocess.Popen([sys.executable, '-c', {spawn!r}], "
             "stdout=subprocess.PIPE, text=True) for _ in range(2)]\n"
             "print(*[x for c in cmds for x in (c.pid, int(c.stdout.readline()))], flush=True)\n"
             "import time; time.sleep(120)\n")
    top = subprocess.Popen([sys.executable, "-c", group], stdout=subprocess.PIPE, text=True,
                           start_new_session=True)
    pids: list[int] = []
    try:
        assert top.stdout is not None
        pids = [int(v) for v in top.stdout.readline().split()]
        command, server, sibling, kept = pids
        assert server in _children(command) and kept in _children(sibling)
        os.kill(command, signal.SIGKILL)
        deadline = time.monotonic() + 10
        while server in _children(command) and time.monotonic() < deadline:
            time.sleep(0.05)  # re-parented once the kernel has reaped the command
        assert _orphaned_servers(top.pid) == [server]
    finally:
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        top.kill()
        top.wait(timeout=30)


@pytest.mark.parametrize(("kind", "name", "content", "says"), [
    ("mesh", "huge.ply", b"ply\nformat ascii 1.0\nelement vertex 999999999\nproperty float x\n"
     b"property float y\nproperty float z\nelement face 1\nproperty list uchar int "
     b"vertex_indices\nend_header\n0 0 0\n", "declares 999,999,999 vertices, more than the "
     "3,000,000 tipforge reads: decimate it first"),
    ("mesh", "lying.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
     b"property float y\nproperty float z\nelement face 90000\nproperty list uchar int "
     b"vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "declares 90,000 face "
     "elements, but its"),
    ("mesh", "big.stl", b"\0" * 80 + (5_200_000).to_bytes(4, "little") + b"\0" * 50,
     "declares 5,200,000 triangles, more than the 1,000,000 tipforge reads"),
    ("mesh", "short.stl", b"\0" * 80 + (1000).to_bytes(4, "little") + b"\0" * 50,
     "declares 1,000 triangles, but its 134 bytes hold at most 1"),
    ("cloud", "huge.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999\n"
     b"property float x\nproperty float y\nproperty float z\nend_header\n" + b"\0" * 6000,
     "declares 99,999,999 points, more than the 2,000,000 tipforge reads: thin it first"),
    ("cloud", "huge.pcd", b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
     b"COUNT 1 1 1\nWIDTH 3000000\nHEIGHT 1\nPOINTS 3000000\nDATA ascii\n0 0 0\n",
     "declares 3,000,000 points, more than the 2,000,000"),
])
def test_files_that_declare_more_than_they_or_tipforge_hold_are_refused_before_reading(
        tmp_path, kind, name, content, says):
    """The counts a PLY, PCD or binary STL header declares are checked against documented
    bounds (tipforge.file_counts) and against what the file's bytes hold, before any reader
    allocates (was: std::bad_alloc for a 130-byte PLY declaring a billion vertices, 2.5 GB
    for one declaring 100 M, a 5.2 M-face mesh through catalog check at 4.9 GB): `catalog
    check` refuses in one line naming the object, the file and the bound, exit 2."""
    (tmp_path / name).write_bytes(content)
    entry = "mesh" if kind == "mesh" else "cloud"
    (tmp_path / "cat.yaml").write_text(f"catalog: big\nobjects:\n  - name: scan\n"
                                       f"    {entry}: {{path: {name}}}\n")
    result = runner.invoke(app, ["catalog", "check", str(tmp_path / "cat.yaml")])
    assert result.exit_code == 2, result.output
    line = _one_line_error(result.output)
    assert "'scan'" in line and name in line and says in line, line


def test_a_malformed_cloud_is_one_line_with_rplys_reason_and_no_stray_line(tmp_path, capfd):
    """open3d's PLY reader (RPly) prints its errors on file descriptor 2, past Python (was: a
    stray "RPly: Error reading ..." line beside the one-line error): its reason is in the one
    line, and nothing else reaches the descriptor."""
    (tmp_path / "bad.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x"
                                      "\nproperty float y\nproperty float z\nend_header\n0 0 0\n"
                                      "1 x 0\n")
    (tmp_path / "cat.yaml").write_text("catalog: c\nobjects:\n  - name: b\n"
                                       "    cloud: {path: bad.ply}\n")
    capfd.readouterr()
    result = runner.invoke(app, ["catalog", "check", str(tmp_path / "cat.yaml")])
    assert result.exit_code == 2, result.output
    line = _one_line_error(result.output)
    assert "RPly: Error reading 'y' of 'vertex' number 1" in line and "'b'" in line
    assert "RPly" not in capfd.readouterr().err


def test_the_console_shows_bad_input_and_the_machines_faults_in_one_line_and_bugs_in_full(
        prefect_api):
    """Prefect logs a failed task with its exception: on the console (flows.logs.ConsoleHandler)
    bad input and the machine's own faults (a full disk, a read-only place; were: six
    tracebacks before the command's one line) are their message alone, and a bug keeps its
    traceback. (``prefect_api``: flows.logs imports Prefect, after the session's settings.)"""
    import logging

    from flows.logs import ConsoleHandler

    handler = ConsoleHandler()
    handler.setFormatter(logging.Formatter("%(message)s"))
    for exc, traced in ((TipforgeError("object 'x': bad"), False),
                        (OSError(errno.ENOSPC, "No space left on device", "/r/p.parquet"), False),
                        (OSError(errno.EROFS, "Read-only file system", "/r"), False),
                        (OSError(errno.ENOENT, "No such file", "/r"), True),
                        (ValueError("a bug"), True)):
        try:
            raise exc
        except BaseException:
            record = logging.LogRecord("prefect", logging.ERROR, __file__, 1,
                                       "Task run failed", None, sys.exc_info())
        text = handler.format(record)
        assert ("Traceback" in text) is traced, (exc, text)
