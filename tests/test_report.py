"""The HTML report, checked as a person sees it: in a real browser (Debian's chromium)."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import pyarrow as pa
import pytest
from typer.testing import CliRunner

from cli import app
from reports import build_index, build_report
from reports.build import BUILD_MARK
from tests.conftest import EVIL, FLOW_EVALUATE_ARGS, PipelineRun
from tipforge.app import store

ROOT = Path(__file__).resolve().parents[1]
OUTPUT = ROOT / ".test-output"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


@pytest.fixture(scope="module")
def run_dir(pipeline_run: PipelineRun) -> Path:
    assert f"report: {pipeline_run.run_dir / 'report.html'}" in pipeline_run.output
    return pipeline_run.run_dir


pytestmark = pytest.mark.slow


def strip_build_time(html: str) -> str:
    return re.sub(re.escape(BUILD_MARK) + ".*?" + re.escape(BUILD_MARK), "", html)


def test_report_is_a_pure_function_of_the_run(run_dir):
    first = (run_dir / "report.html").read_text()
    build_report(run_dir)
    second = (run_dir / "report.html").read_text()
    assert strip_build_time(first) == strip_build_time(second)
    assert (run_dir / "figures" / "elbow.svg").is_file()
    assert (run_dir / "figures" / "design_residuals.svg").is_file()
    assert (run_dir / "figures" / "planner_residuals.svg").is_file()
    assert len(list((run_dir / "report_data").glob("*.csv"))) >= 5
    assert (run_dir / "report.html").stat().st_size < 15e6


def test_strings_are_escaped(run_dir):
    html = (run_dir / "report.html").read_text()
    assert EVIL not in html
    assert "&lt;img src=x onerror=alert(1)&gt;" in html
    for svg_file in (run_dir / "figures").rglob("*.svg"):
        assert EVIL not in svg_file.read_text()
    index = build_index(run_dir.parent).read_text()
    assert "<img" not in index


def test_report_command(run_dir):
    result = CliRunner().invoke(app, ["report", str(run_dir)])
    assert result.exit_code == 0 and "report.html" in result.output
    bad = CliRunner().invoke(app, ["report", str(run_dir / "nothing")])
    assert bad.exit_code == 2 and "not a run directory" in bad.output


#: What a scroll through the page measures at each stop, in the browser: the plotly figures and
#: pictures in view and how many of them are drawn, and the live WebGL scenes on the page.
SCROLL_PROBE = """() => { const vh = innerHeight; let plots = 0, drawn = 0, imgs = 0, loaded = 0;
  const ids = [];
  document.querySelectorAll('.plot').forEach(d => { const r = d.getBoundingClientRect();
    if (r.bottom > 0 && r.top < vh) { plots++; const s = d.querySelector('svg.main-svg');
      if (s && s.getBoundingClientRect().width > 0) { drawn++; ids.push(d.id); } } });
  document.querySelectorAll('img').forEach(i => { const r = i.getBoundingClientRect();
    if (r.bottom > 0 && r.top < vh) { imgs++; if (i.complete && i.naturalWidth > 0) loaded++; } });
  return {plots, drawn, imgs, loaded, ids,
          scenes: document.querySelectorAll('.gl-container').length}; }"""


def browse(report: Path, home: Path, actions=None, stride: float = 1.0) -> dict:
    """Open ``report`` in Chromium offline and scroll through it, a viewport at a time (times
    ``stride``), waiting at each stop for what comes into view; then run ``actions(page)``.
    Returns the console errors, requests, dialogs, the probe at every stop and the page."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout
    from playwright.sync_api import sync_playwright

    out: dict = {"errors": [], "requests": [], "dialogs": [], "stops": []}
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=CHROMIUM,
            args=["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--no-first-run", "--disable-sync"],
            env={**os.environ, "HOME": str(home)})
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        page.on("console", lambda m: out["errors"].append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: out["errors"].append(str(e)))
        page.on("request", lambda r: out["requests"].append(r.url))
        page.on("dialog", lambda d: (out["dialogs"].append(d.message), d.dismiss()))
        page.goto(report.as_uri())
        height = page.evaluate("document.body.scrollHeight")
        out["figures"] = page.eval_on_selector_all(".plot", "els => els.map(e => e.id)")
        step = int(900 * stride)
        for y in range(0, height, step):
            page.evaluate(f"window.scrollTo(0, {y})")
            try:  # what is in view gets drawn and loaded; if not, the stop records it blank
                page.wait_for_function(f"(() => {{ const s = ({SCROLL_PROBE})(); return "
                                       "s.drawn === s.plots && s.loaded === s.imgs; })()",
                                       timeout=5000)
            except PlaywrightTimeout:
                pass
            out["stops"].append({"y": y, **page.evaluate(SCROLL_PROBE)})
        page.evaluate("window.scrollTo(0, 0)")
        out["text"] = page.inner_text("body")
        out["failures"] = page.inner_text("#failure-list")
        if actions is not None:
            out["actions"] = actions(page)
        browser.close()
    return out


def check_browsed(seen: dict, every_figure: bool = True) -> None:
    """No error, nothing fetched, nothing blank at any stop, few live WebGL scenes; with
    ``every_figure`` (a scroll a viewport at a time) every figure was seen drawn."""
    assert seen["errors"] == []
    assert [u for u in seen["requests"] if not u.startswith(("file://", "data:", "blob:"))] == []
    blank = [s for s in seen["stops"] if s["drawn"] < s["plots"] or s["loaded"] < s["imgs"]]
    assert blank == [], blank[:5]
    assert len(seen["figures"]) >= 8
    if every_figure:
        drawn = {i for s in seen["stops"] for i in s["ids"]}
        assert drawn == set(seen["figures"]), set(seen["figures"]) - drawn
    assert max(s["scenes"] for s in seen["stops"]) <= MAX_LIVE_SCENES
    assert seen["dialogs"] == []


#: Live WebGL scenes allowed at once (Chromium keeps 16 per page; plotly's docs say 4-8 are
#: safe): what is near the screen, and the shared 3-D viewer.
MAX_LIVE_SCENES = 6


@pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="chromium is installed by make test")
def test_report_in_a_real_browser(run_dir, tmp_path):
    """The pipeline run's report in Debian's chromium (a real browser, offline): every figure
    draws, nothing is fetched from the network and no script errors; only a browser renders
    plotly's WebGL and runs the page's scripts, so no cheaper test can see this."""
    home = tmp_path / "home"
    home.mkdir()

    def shots(page):
        OUTPUT.mkdir(exist_ok=True)
        page.screenshot(path=str(OUTPUT / "report.png"))
        page.evaluate("document.getElementById('stability').scrollIntoView()")
        page.wait_for_function("document.querySelector('#stability ~ figure .main-svg')")
        page.wait_for_timeout(500)
        page.screenshot(path=str(OUTPUT / "report-stability.png"))
        return {"grasps": page.eval_on_selector_all("figure.grasp", "els => els.length"),
                "stability": page.inner_text("body")}

    seen = browse(run_dir / "report.html", home, shots)
    check_browsed(seen)
    assert "broken-scan" in seen["failures"]
    assert seen["actions"]["grasps"] > 0  # grasp pictures
    assert EVIL in seen["text"]  # shown as text
    assert "dynamometer limit 30 N" in seen["actions"]["stability"]  # drawn once in view


@pytest.fixture(scope="module")
def large_run(run_dir, tmp_path_factory) -> Path:
    """The pipeline run's objects repeated to a 100-object dataset (7 pairs each), reported."""
    from tests.datasets import replicated_run

    run = replicated_run(run_dir, tmp_path_factory.mktemp("large") / "run-x100", 100)
    build_report(run)
    return run


def _bytes(run: Path) -> int:
    report = [run / "report.html", run / "figures", run / "report_data"]
    return sum(f.stat().st_size for p in report for f in ([p] if p.is_file() else p.rglob("*"))
               if f.is_file())


@pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="chromium is installed by make test")
def test_a_100_object_report_holds_up_in_a_real_browser(large_run, tmp_path):
    """A 100-object run's report in chromium: it loads, its tables sort, and opening scenes
    one after another never keeps more live WebGL scenes than MAX_LIVE_SCENES (Chromium keeps
    at most 16 contexts a page): a limit only a real browser enforces, reached only at this
    size."""
    home = tmp_path / "home"
    home.mkdir()
    plans = store.read_table(large_run, "plans").to_pandas()
    assert plans.object.nunique() == 100
    assert _bytes(large_run) < 15e6  # the page and everything it loads
    ok = plans[plans.status == "ok"]
    assert len(list((large_run / "figures" / "grasps").glob("*__*.svg"))) == len(ok)

    def use(page):
        buttons = page.locator("button.view3d")
        canvases = []
        for k in (0, 5):  # one viewer, one scene, whichever object is open
            buttons.nth(k).scroll_into_view_if_needed()
            buttons.nth(k).click()
            page.wait_for_function("document.querySelectorAll('#viewer-plot .gl-container')"
                                   ".length === 1", timeout=20000)
            canvases.append(page.evaluate("document.querySelectorAll('.gl-container').length"))
            page.keyboard.press("Escape")
            page.wait_for_timeout(300)
        header = page.locator("#dataset-table th", has_text="residual (mm)")
        header.click()
        values = page.eval_on_selector_all(
            "#dataset-table tbody tr", "rows => rows.map(r => r.cells[4].dataset.v)")
        return {"canvases": canvases, "sorted": values}

    seen = browse(large_run / "report.html", home, use, stride=2.0)
    check_browsed(seen, every_figure=False)
    assert max(seen["actions"]["canvases"]) <= MAX_LIVE_SCENES
    numbers = [float(v) for v in seen["actions"]["sorted"] if v != ""]
    assert numbers == sorted(numbers) and len(numbers) == len(ok)


def test_provenance_names_every_catalog_each_stage_read(run_dir, tmp_path):
    """The pipeline's run (training A, benchmark S), then evaluated against B and then C: the
    manifest keeps every stage in order with what it read, its digests and timings, and the
    report shows them all."""
    import json
    import shutil

    from tipforge.app import runs
    from tipforge.catalog import load_catalog

    run = tmp_path / run_dir.name
    shutil.copytree(run_dir, run)
    cats = {}
    for name, shape in (("B", "{type: sphere, radius: 0.03}"),
                        ("C", "{type: box, extents: [0.04, 0.05, 0.06]}")):
        cats[name] = tmp_path / f"{name}.yaml"
        cats[name].write_text(f"catalog: cat-{name}\nobjects:\n  - name: thing-{name}\n"
                              f"    shape: {shape}\n")
        result = CliRunner().invoke(app, ["evaluate", str(run), "--benchmark", str(cats[name]),
                                          "--pair", "flat-flat", *FLOW_EVALUATE_ARGS])
        assert result.exit_code == 0, result.output
    manifest = runs.read_manifest(run)
    stages = manifest["stages"]
    evaluations = [s for s in stages if s["stage"] == "evaluate"]
    # each evaluation is followed by its recommendation, a stage of its own
    assert [s["stage"] for s in stages][-4:] == ["evaluate", "recommend"] * 2
    assert stages[0]["stage"] == "design" and "training" in stages[0]["catalogs"]
    assert "benchmark" in evaluations[0]["catalogs"]  # the pipeline's own
    for stage, name in zip(evaluations[-2:], "BC", strict=True):
        record = stage["catalogs"]["benchmark"]
        assert record["name"] == f"cat-{name}" and record["path"] == str(cats[name].resolve())
        assert record["sha256"] == load_catalog(cats[name]).digest
        assert stage["status"] == "completed" and stage["timings_s"]
        assert [list(p) for p in stage["parameters"]["pairs"]] == [["flat", "flat"]]
    assert manifest["versions"]["tipforge"] and "git_revision" in manifest
    html = (run / "report.html").read_text()
    for stage in stages:
        for record in stage["catalogs"].values():
            if "sha256" in record:
                assert record["sha256"][:16] in html
    assert str(cats["B"].resolve()) in html and str(cats["C"].resolve()) in html
    assert json.loads((run / "manifest.json").read_text())["stages"] == stages


@pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="chromium is installed by make test")
def test_the_index_compares_any_two_runs(run_dir, tmp_path):
    """Three runs on one root: the index compares the newest two by default, any two on
    request, over the (object, pair) plans they share."""
    import json
    import shutil

    from playwright.sync_api import sync_playwright

    root = tmp_path / "runs"
    names = ["run-20300101-000001", "run-20300101-000002", "run-20300101-000003"]
    for k, name in enumerate(names):
        run = root / name
        shutil.copytree(run_dir, run, ignore=shutil.ignore_patterns("report*", "figures"))
        manifest = json.loads((run / "manifest.json").read_text())
        manifest["created"] = f"2030-01-01T00:00:0{k + 1}+00:00"
        (run / "manifest.json").write_text(json.dumps(manifest))
        plans = store.read_table(run, "plans").to_pandas()
        plans["rms_mm"] = plans.rms_mm + 0.1 * k  # each run 0.1 mm worse than the one before
        if k == 2:
            plans = plans[plans.object != plans.object.iloc[0]]  # one object fewer
        store.write_table(run, "plans", pa.Table.from_pandas(plans, preserve_index=False),
                          schema="plans")
    index = build_index(root)
    home = tmp_path / "home"
    home.mkdir()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox",
                                                                    "--disable-gpu"],
                                    env={**os.environ, "HOME": str(home)})
        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(index.as_uri())

        def changes() -> list[str]:
            return page.eval_on_selector_all("#comparison tbody tr",
                                             "rows => rows.map(r => r.cells[5].textContent)")
        newest_two = changes()
        page.select_option("#run-b", names[0])
        newest_oldest = changes()
        browser.close()
    plans = store.read_table(run_dir, "plans").to_pandas()
    last = plans[plans.object != plans.object.iloc[0]]
    feasible = last.rms_mm.notna()
    assert errors == []
    assert len(newest_two) == len(last)  # only the plans both runs have
    assert [float(c) for c, f in zip(newest_two, feasible, strict=True) if f] == \
        pytest.approx([0.1] * int(feasible.sum()))
    assert [float(c) for c, f in zip(newest_oldest, feasible, strict=True) if f] == \
        pytest.approx([0.2] * int(feasible.sum()))


#: A benchmark whose scanned entries repeat a full entry's shape (box, can) or have none (lone).
PERCEPTION_CATALOG = f"""
catalog: scanned
objects:
  - name: box
    shape: {{type: box, extents: [0.04, 0.05, 0.06]}}
  - name: box-2v
    shape: {{type: box, extents: [0.04, 0.05, 0.06]}}
  - name: box-1v
    shape: {{type: box, extents: [0.04, 0.05, 0.06]}}
  - name: can
    shape: {{type: cylinder, radius: 0.03, height: 0.08}}
  - name: can-2v
    shape: {{type: cylinder, radius: 0.03, height: 0.08}}
  - name: "{EVIL}"
    shape: {{type: cylinder, radius: 0.03, height: 0.08}}
  - name: lone-2v
    shape: {{type: sphere, radius: 0.03}}
"""

#: The scans of the catalog above: entry -> cameras (the catalog's ``views: {{count: N}}``).
PERCEPTION_VIEWS = {"box-2v": 2, "box-1v": 1, "can-2v": 2, EVIL: 1, "lone-2v": 2}


def _plan_row(obj, pair, perception, truth, seconds, free=True):
    """A ``plans`` row: a grasp with residual ``truth`` (mm) on the true mesh (None: no
    grasp; free None: judged without a gripper or not on a mesh)."""
    ok = truth is not None or perception == "cloud"
    tip_a, tip_b = pair.split("-")
    return {"object": obj, "pair": pair, "tip_a": tip_a, "tip_b": tip_b,
            "status": "ok" if ok else "infeasible", "message": "", "feasible": ok,
            "rms_mm": 0.5 if ok else None, "mode": "realistic",
            "collision_free": True if ok else None,
            "lines": [], "feasible_lines": [], "evaluated": [], "scored": [], "rejected": [],
            "seconds": seconds, "seed": 0, "run_id": "run", "benchmark": None,
            "perception": perception, "truth_touched": None if truth is None else True,
            "truth_rms_mm": truth, "truth_collision_free": free if truth is not None else None}


def _perception_run(tmp_path, rows, monkeypatch) -> Path:
    """A run that evaluated :data:`PERCEPTION_CATALOG` into the plans ``rows``, its scanned
    entries seen as :data:`PERCEPTION_VIEWS` says."""
    from types import SimpleNamespace

    from tipforge.app import runs
    from tipforge.app.runview import RunView
    from tipforge.catalog import load_catalog

    path = tmp_path / "scanned.yaml"
    path.write_text(PERCEPTION_CATALOG)
    catalog = load_catalog(path)
    run = tmp_path / "run"
    runs.begin_stage(run, "evaluate", {}, {"benchmark": {"name": catalog.name,
                                                         "path": str(path),
                                                         "sha256": catalog.digest}}, seed=0)
    runs.end_stage(run, "evaluate", "completed")
    store.write_table(run, "plans", store.rows_table("plans", rows))
    for name in ("plan_points", "stability", "robustness"):  # nothing pull-tested
        store.write_table(run, name, store.rows_table(name, []))
    # the catalog's scan entries as tipforge.catalog will give them (views, cloud)
    objects = tuple(SimpleNamespace(name=o.name, shape=o.shape, mesh=o.mesh, cloud=None,
                                    views=(SimpleNamespace(views=PERCEPTION_VIEWS[o.name])
                                           if o.name in PERCEPTION_VIEWS else None))
                    for o in catalog.objects)

    class Scanned:  # the meshes are the real entries'
        name, names = catalog.name, catalog.names

        def __init__(self) -> None:
            self.objects = objects

        def __getitem__(self, name):
            return catalog[name]

    monkeypatch.setattr(RunView, "catalog", property(lambda self: Scanned()))
    return run


def test_the_perception_section_compares_scans_with_the_full_mesh(tmp_path, monkeypatch):
    import pandas as pd

    rows = []
    for pair in ("flat-flat", "I-II"):
        rows += [_plan_row("box", pair, "mesh", 1.0, 2.0),
                 _plan_row("can", pair, "mesh", 2.0, 4.0),
                 _plan_row("box-2v", pair, "2 views", 1.5, 6.0),
                 _plan_row("can-2v", pair, "2 views", 5.0, 12.0),
                 _plan_row("lone-2v", pair, "2 views", 0.5, 9.0),  # no full mesh: no ratio
                 _plan_row("box-1v", pair, "1 view", None, 1.0),
                 _plan_row(EVIL, pair, "1 view", 3.0, 3.0, free=False),
                 _plan_row("scan.ply", pair, "cloud", None, 5.0)]  # a cloud file: no truth
    run = _perception_run(tmp_path, rows, monkeypatch)
    html = build_report(run).read_text()
    assert '<h2 id="perception">What perception costs' in html
    assert '<a href="#perception">perception</a>' in html
    assert html.index('id="planning"') < html.index('id="perception"') < html.index(
        'id="dataset"')
    assert EVIL not in html and "&lt;img src=x onerror=alert(1)&gt;" in html
    numbers = pd.read_csv(run / "report_data" / f"perception_{store.file_key('I-II')}.csv")
    assert list(numbers.perception) == ["mesh", "2 views", "1 view", "cloud"]
    by = numbers.set_index("perception")
    # 2 views: box-2v 1.5 / 1.0 and can-2v 5.0 / 2.0 (lone-2v has no full mesh): median 2.0
    assert by.loc["2 views", "median ratio to full mesh"] == pytest.approx(2.0)
    assert by.loc["2 views", "median residual on truth (mm)"] == pytest.approx(1.5)
    assert by.loc["mesh", "median ratio to full mesh"] == pytest.approx(1.0)
    assert by.loc["1 view", "median ratio to full mesh"] == pytest.approx(1.5)  # 3.0 / 2.0
    assert by.loc["1 view", "planned share"] == pytest.approx(0.5)
    assert by.loc["1 view", "free share"] == pytest.approx(0.0)
    assert by.loc["2 views", "free share"] == pytest.approx(1.0)
    # seconds: 2 views' median 9 against the mesh plans' 3
    assert by.loc["2 views", "seconds / mesh"] == pytest.approx(3.0)
    assert pd.isna(by.loc["cloud", "free share"]) and by.loc["cloud", "planned share"] == 1.0
    assert "no true mesh" in html
    assert "full mesh vs 2 views vs 1 view vs cloud" in html
    objects = pd.read_csv(run / "report_data" / "perception_objects.csv")
    lone = objects[(objects.object == "lone-2v") & (objects.pair == "flat-flat")]
    assert pd.isna(lone.ratio.iloc[0]) and pd.isna(lone["full mesh"].iloc[0])
    assert set(objects[objects.object == EVIL]["full mesh"]) == {"can"}


def test_a_mesh_only_run_has_no_perception_section(tmp_path, monkeypatch):
    import pandas as pd

    from reports.sections import perception

    rows = [_plan_row("box", "flat-flat", "mesh", 1.0, 2.0),
            _plan_row("can", "flat-flat", "mesh", None, 4.0)]
    run = _perception_run(tmp_path, rows, monkeypatch)
    html = build_report(run).read_text()
    assert 'id="perception"' not in html and "#perception" not in html
    assert not list((run / "report_data").glob("perception*")) if (
        run / "report_data").exists() else True
    assert not perception.shown(pd.DataFrame({"object": ["box"]}))  # a run from before it
