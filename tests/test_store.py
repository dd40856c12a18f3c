from __future__ import annotations

import duckdb
import numpy as np
import pyarrow as pa
import pytest

from tipforge.app import store
from tipforge.app.schemas import KEYS
from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.contact import TipShape
from tipforge.errors import StoreError
from tipforge.training import catalog_areas


@pytest.fixture(scope="module")
def training_areas():
    return catalog_areas(load_catalog(shipped_catalog("training")), TipShape(), 1e6, seed=7)


def test_contact_areas_round_trip(tmp_path, training_areas):
    path = store.write_table(tmp_path, "contact_areas", store.areas_table(training_areas))
    back = store.areas_from_table(store.read_table(tmp_path, "contact_areas"))
    assert path.name == "contact_areas.parquet"
    assert len(back) == len(training_areas) == 12
    for a, b in zip(training_areas, back, strict=True):
        assert (a.area_id, a.object, a.grasp, a.finger, a.label) == (
            b.area_id, b.object, b.grasp, b.finger, b.label)
        assert np.array_equal(a.area.points, b.area.points)
        assert np.array_equal(a.area.frame, b.area.frame)
        for k in ("center", "normal", "pointing"):
            assert np.array_equal(getattr(a, k), getattr(b, k))


def test_differences_round_trip_and_duckdb(tmp_path, rng):
    g = rng.random((7, 7))
    g = g + g.T
    np.fill_diagonal(g, 0)
    path = store.write_table(tmp_path, "differences", store.differences_table(g))
    assert np.array_equal(store.gamma_from_table(store.read_table(tmp_path, "differences")), g)
    rows = duckdb.sql(f"select i, j, gamma from '{path}' where i = 2 and j = 5").fetchall()
    assert rows == [(2, 5, g[2, 5])]
    assert duckdb.sql(f"select count(*) from '{path}'").fetchall() == [(42,)]


def test_duckdb_reads_contact_area_points(tmp_path, training_areas):
    path = store.write_table(tmp_path, "contact_areas", store.areas_table(training_areas))
    n, first = duckdb.sql(
        f"select n_points, points[1] from '{path}' where area_id = 3").fetchall()[0]
    assert n == len(training_areas[3].area.points)
    assert np.allclose(first, training_areas[3].area.points[0])


def test_schema_violations_are_refused_and_keep_the_stored_table(tmp_path, rng):
    g = np.ones((3, 3)) - np.eye(3)
    store.write_table(tmp_path, "differences", store.differences_table(g))
    before = (tmp_path / "differences.parquet").read_bytes()
    bad = [
        pa.table({"i": [0], "j": [1]}),
        pa.table({"i": [0], "j": [1], "gamma": ["high"]}),
        pa.table({"i": [0], "j": [1], "gamma": [None]}, schema=pa.schema(
            [("i", pa.int32()), ("j", pa.int32()), ("gamma", pa.float64())])),
    ]
    for table in bad:
        with pytest.raises(StoreError, match="differences"):
            store.write_table(tmp_path, "differences", table)
    with pytest.raises(StoreError, match="unknown table"):
        store.write_table(tmp_path, "nonsense", bad[0])
    assert (tmp_path / "differences.parquet").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["differences.parquet"]


def test_manifest_round_trip(tmp_path):
    from tipforge.app import runs

    m = {"parameters": {"density": 1e6, "tip": {"width": 0.02}}, "seed": np.int64(3)}
    runs.write_manifest(tmp_path, m)
    back = runs.read_manifest(tmp_path)
    assert back == {"parameters": {"density": 1e6, "tip": {"width": 0.02}}, "seed": 3}
    assert "numpy" in runs.package_versions()


def test_elbow_and_primitives_round_trip(tmp_path):
    from tipforge.clustering import elbow

    rng = np.random.default_rng(0)
    a = rng.random((6, 6))
    g = a + a.T
    np.fill_diagonal(g, 0)
    e = elbow(g, 6)
    store.write_table(tmp_path, "elbow", store.elbow_table(e))
    store.write_table(tmp_path, "primitives", store.primitives_table(range(6), e.best.labels,
                                                                      e.chosen))
    rows = store.read_table(tmp_path, "elbow").to_pylist()
    assert [r["k"] for r in rows] == list(range(1, 7))
    assert rows[-1]["w"] is None  # K = N: no pairs, W undefined
    assert [r["chosen"] for r in rows].count(True) == 1
    prim = store.read_table(tmp_path, "primitives")
    assert prim.column("primitive").to_pylist() == e.best.labels.tolist()


def test_fingertips_table_round_trip(tmp_path, training_areas):
    from tipforge.fingertip import design, flat

    tip = TipShape()
    d = design([a.area.points for a in training_areas[8:12]], tip)
    rows = [store.fingertip_row("I", 0, d, 4), store.fingertip_row("flat", None, flat(tip), 0)]
    store.write_table(tmp_path, "fingertips", store.rows_table("fingertips", rows))
    back = store.read_table(tmp_path, "fingertips").to_pylist()
    assert back[1]["primitive"] is None and back[1]["initial_objective"] is None
    assert back[1]["lsq_objective"] is None and back[1]["starts"] == 0
    assert back[0]["lsq_objective"] == d.lsq_objective >= d.objective
    assert back[0]["starts"] == len(d.start_objectives) > 3
    optima = np.array(d.start_objectives)
    assert back[0]["start_spread"] == pytest.approx((optima.max() - optima.min()) / optima.min())
    again = store.design_from_row(back[0])
    assert np.array_equal(again.control, d.control)
    assert again.tip == tip and again.objective == d.objective



def test_a_table_whose_rows_repeat_a_key_is_refused_on_reading_and_never_written(tmp_path):
    """Every row of a table has a key of its own (tipforge.app.schemas.KEYS): a file whose
    rows repeat one is refused on reading in one line naming the table, the key's columns and
    the repeated value; a table with a repeated key is never written (that is a bug: what is
    written comes from tables checked on reading) and the stored one is kept."""
    import pyarrow.parquet as pq

    g = np.ones((3, 3)) - np.eye(3)
    path = store.write_table(tmp_path, "differences", store.differences_table(g))
    before = path.read_bytes()
    table = store.read_table(tmp_path, "differences")
    twice = pa.concat_tables([table, table.slice(2, 1)])
    with pytest.raises(ValueError, match="repeats a key: i=1, j=0"):
        store.write_table(tmp_path, "differences", twice)
    assert path.read_bytes() == before
    pq.write_table(twice, path)
    with pytest.raises(StoreError) as info:
        store.read_table(tmp_path, "differences")
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    assert "rows repeat the key (i, j): i=1, j=0 (2 rows)" in message
    # every table the store knows has a key, but plan_points (two lines may share a contact)
    assert set(store.SCHEMAS) - set(KEYS) == {"plan_points"}
    assert all(set(k) <= set(store.SCHEMAS[n].names) for n, k in KEYS.items())
