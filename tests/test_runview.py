"""The typed manifest and the read model of a run (tipforge.app.manifest, tipforge.app.runview)."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pytest

from tipforge.app import runs, store
from tipforge.app.manifest import Manifest
from tipforge.app.runview import RunView
from tipforge.contact import TipShape
from tipforge.errors import StoreError
from tipforge.fingertip import flat


def _recorded_run(tmp_path):
    """A run with a design and an evaluation recorded, as the flows record them."""
    run = tmp_path / "run"
    runs.begin_stage(run, "design", {"k": 3}, {"training": {"name": "t", "path": "/t.yaml",
                                                            "sha256": "ab" * 32}}, seed=5,
                     config={"seed": 5, "design": {"k": 3}})
    runs.end_stage(run, "design", "completed", timings={"cluster": 1.5, "design": 2.0},
                   final=False)
    runs.begin_stage(run, "evaluate", {"planner": {"iterations": 9}, "stability": {"mu": 0.4}},
                     {"benchmark": {"name": "b", "path": "/b.yaml", "sha256": "cd" * 32}},
                     seed=5, config={"benchmark": "/b.yaml", "evaluate": {"iterations": 9}})
    runs.end_stage(run, "evaluate", "completed", timings={"plan": 4.0})
    return run


def test_a_recorded_run_reads_back_as_typed_values(tmp_path):
    run = _recorded_run(tmp_path)
    m = runs.load_manifest(run)
    assert (m.run_id, m.status, m.seed) == ("run", "completed", 5)
    assert [(s.stage, s.status, s.seed) for s in m.stages] == [
        ("design", "completed", 5), ("evaluate", "completed", 5)]
    assert m.stages[0].seconds == 3.5 and m.stages[0].catalogs["training"].name == "t"
    assert m.benchmark is not None and (m.benchmark.name, m.benchmark.path) == ("b", "/b.yaml")
    assert m.evaluated_benchmark == "b"
    assert m.stage_parameters("evaluate")["planner"] == {"iterations": 9}
    assert m.stage_parameters("physics") == {}
    last = m.last("design")
    assert last is not None and last.parameters == {"k": 3}
    assert m.last("physics") is None
    assert m.config is not None and m.config["benchmark"] == "/b.yaml"
    assert m.timings_s["evaluate.plan"] == 4.0 and "numpy" in m.versions


def test_the_typed_manifest_keeps_the_keys_it_does_not_know(tmp_path):
    run = _recorded_run(tmp_path)
    raw = runs.read_manifest(run)
    raw["a_later_key"] = {"x": 1}
    runs.write_manifest(run, raw)
    m = runs.load_manifest(run)
    assert m.raw == raw and m.raw["a_later_key"] == {"x": 1}
    assert Manifest.from_mapping(raw, "here") == m


@pytest.mark.parametrize(("edit", "message"), [
    ({"seed": "seven"}, "seed: expected an integer seed, got 'seven'"),
    ({"status": "done"}, "status: expected one of running, completed, failed, interrupted, "
                         "got 'done'"),
    ({"stages": {"design": {}}}, "stages: expected a list, got dict"),
    ({"catalogs": {"benchmark": "b.yaml"}},
     "catalogs.benchmark: expected a mapping, got str 'b.yaml'"),
    ({"parameters": {"evaluate": 3}}, "parameters.evaluate: expected a mapping, got int 3"),
])
def test_a_manifest_of_the_wrong_shape_names_its_file_key_and_value(tmp_path, edit, message):
    run = _recorded_run(tmp_path)
    raw = {**runs.read_manifest(run), **edit}
    runs.write_manifest(run, raw)
    before = (run / runs.MANIFEST).read_bytes()
    with pytest.raises(StoreError) as err:
        runs.load_manifest(run)
    assert str(run / runs.MANIFEST) in str(err.value) and message in str(err.value)
    assert (run / runs.MANIFEST).read_bytes() == before  # reading changes nothing


def test_a_stage_record_of_the_wrong_shape_names_the_stage(tmp_path):
    run = _recorded_run(tmp_path)
    raw = runs.read_manifest(run)
    raw["stages"][1]["seed"] = 1.5
    runs.write_manifest(run, raw)
    with pytest.raises(StoreError, match=r"stages\[1\] \(evaluate\)\.seed: expected an "
                                         r"integer seed, got 1\.5"):
        runs.load_manifest(run)
    raw["stages"][1]["seed"] = 5
    raw["stages"][0]["catalogs"]["training"]["name"] = 7
    runs.write_manifest(run, raw)
    with pytest.raises(StoreError) as err:
        runs.load_manifest(run)
    assert str(err.value).endswith(": stages[0] (design).catalogs.training.name: expected text, "
                                   "got 7")


def test_the_index_lists_a_run_whose_record_is_damaged(tmp_path):
    from reports.index import build_index

    run = _recorded_run(tmp_path)
    raw = {**runs.read_manifest(run), "seed": "seven"}
    runs.write_manifest(run, raw)
    html = build_index(tmp_path).read_text()
    assert "unreadable" in html and "seed: expected an integer seed, got &#x27;seven&#x27;" in html


def _plans(objects_benchmarks):
    rows = [{"object": o, "benchmark": b} for o, b in objects_benchmarks]
    return pa.table({"object": [r["object"] for r in rows],
                     "benchmark": pa.array([r["benchmark"] for r in rows], pa.string())})


def test_the_view_reads_each_table_once_and_shows_one_evaluation(tmp_path, monkeypatch):
    run = _recorded_run(tmp_path)
    real = store.read_table
    reads: list[str] = []

    def counted(run_dir, name, schema=None):
        reads.append(name)
        return _plans([("cup", "b"), ("mug", "other"), ("old", None)])

    monkeypatch.setattr(store, "read_table", counted)
    view = RunView.load(run)
    assert view.benchmark == "b"
    first = view.table("plans")
    assert view.table("plans") is first and reads == ["plans"]
    assert first.column("object").to_pylist() == ["cup", "old"]  # b's rows and the unnamed
    other = RunView.load(run, "other").table("plans")
    assert other.column("object").to_pylist() == ["mug", "old"]
    monkeypatch.setattr(store, "read_table", real)


def test_the_view_gives_designs_gripper_and_stability_as_recorded(tmp_path):
    run = _recorded_run(tmp_path)
    tip = TipShape()
    table = store.rows_table("fingertips", [store.fingertip_row("flat", None, flat(tip), 0)])
    store.write_table(run, "fingertips", table)
    view = RunView.load(run)
    assert list(view.designs) == ["flat"] and view.designs is view.designs
    assert np.array_equal(view.designs["flat"].control, flat(tip).control)
    assert view.gripper is None  # the evaluation recorded none: the paper's mode
    assert view.stability_params.mu == 0.4
    assert view.frame("stability") is None and not view.has("stability")


def test_tables_without_their_record_show_every_row_but_a_damaged_record_is_an_error(
        tmp_path):
    loose = tmp_path / "copied"
    loose.mkdir()
    view = RunView.load(loose)
    assert view.manifest is None and view.benchmark is None and view.designs == {}
    with pytest.raises(StoreError, match="records no evaluation"):
        _ = view.catalog
    (loose / runs.MANIFEST).write_text(json.dumps(["not", "a", "manifest"]))
    with pytest.raises(StoreError, match="not a manifest"):
        RunView.load(loose)
