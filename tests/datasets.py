"""Datasets of any size from one real run, for the report's scaling tests and bench/report.py.

A run's objects are repeated under new names (``"<name> #007"``) with the same shapes or mesh
files, and every per-object row of its plan tables is repeated with them: each copy's plans are
the real plans of its original, on the same geometry, so the report draws real grasps at any
dataset size without planning them again.
"""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import yaml

from tipforge.app import store
from tipforge.catalog import safe_yaml

PER_OBJECT = ("plans", "plan_points", "stability", "robustness")
#: Not copied: what the report makes, the parts, and the tables of the source's own objects
#: that are not repeated (the recommendation over them).
SKIP = {"report.html", "figures", "report_data", "parts", "coverage.parquet",
        "recommendation.parquet"}


def replicated_run(source: Path, target: Path, objects: int) -> Path:
    """A copy of run ``source`` at ``target`` whose benchmark holds ``objects`` objects."""
    target.mkdir(parents=True)
    for item in source.iterdir():
        if item.name in SKIP:
            continue
        (shutil.copytree if item.is_dir() else shutil.copy2)(item, target / item.name)
    manifest = json.loads((source / "manifest.json").read_text(encoding="utf-8"))
    cat_path = Path(manifest["catalogs"]["benchmark"]["path"])
    raw = safe_yaml(cat_path)
    plans = store.read_table(source, "plans").to_pandas()
    originals = list(dict.fromkeys(plans.object))
    by_name = {o["name"]: o for o in raw["objects"]}
    names = [(originals[i % len(originals)], f"{originals[i % len(originals)]} #{i:03d}")
             for i in range(objects)]
    entries = []
    for old, new in names:
        entry: dict[str, Any] = copy.deepcopy(dict(by_name[old], name=new))  # no YAML aliases
        if "mesh" in entry:  # catalogs name meshes relative to themselves: copy them along
            source_mesh = (cat_path.parent / entry["mesh"]["path"]).resolve()
            copied = target / "meshes" / source_mesh.name
            if not copied.exists():
                copied.parent.mkdir(exist_ok=True)
                shutil.copy2(source_mesh, copied)
            entry["mesh"] = dict(entry["mesh"], path=f"meshes/{source_mesh.name}")
        entries.append(entry)
    catalog = target / "benchmark.yaml"
    catalog.write_text(yaml.safe_dump({"catalog": f"{raw['catalog']}-x{objects}",
                                       "objects": entries}, allow_unicode=True),
                       encoding="utf-8")
    benchmark = f"{raw['catalog']}-x{objects}"
    for name in PER_OBJECT:
        df = store.read_table(source, name).to_pandas()
        parts = [df[df.object == old].assign(object=new, benchmark=benchmark)
                 for old, new in names]
        table = pa.Table.from_pandas(pd.concat(parts, ignore_index=True), preserve_index=False)
        store.write_table(target, name, table, schema=name)
    record = {"name": benchmark, "path": str(catalog), "sha256": "copy"}
    manifest["catalogs"]["benchmark"] = record
    for stage in manifest.get("stages", []):
        if "benchmark" in stage.get("catalogs", {}):
            stage["catalogs"]["benchmark"] = record
    (target / "manifest.json").write_text(json.dumps(manifest, indent=1), encoding="utf-8")
    return target
