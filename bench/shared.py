"""The 16 meshes of ../shared/meshes as a benchmark catalog, for the benchmarks that evaluate a
dataset of real scans and CAD parts (the product itself never needs them).

``python bench/shared.py DIR`` writes ``DIR/shared.yaml`` and copies the meshes beside it (a
catalog's mesh paths may not leave its folder), each at the scale ``catalog.csv`` suggests
(``scale_note``: metres for the YCB scans, inches for the CAD parts, a 10 cm largest extent for
unitless models).
"""

from __future__ import annotations

import csv
import re
import shutil
import sys
from pathlib import Path

SHARED = Path(__file__).resolve().parents[2] / "shared" / "meshes"


def shared_meshes() -> list[tuple[str, Path, float]]:
    """(name, mesh file, scale to metres) of every shared mesh, in catalog.csv's order."""
    if not (SHARED / "catalog.csv").is_file():
        sys.exit(f"this benchmark needs the shared test meshes in {SHARED}")
    out = []
    for row in csv.DictReader(open(SHARED / "catalog.csv", encoding="utf-8")):
        match = re.search(r"scale=([0-9.]+)", row["scale_note"])
        scale = float(match.group(1)) if match else 1.0
        folder = "ycb" if row["name"][0].isdigit() else "other"
        path = next(p for p in (SHARED / folder).glob(f"{row['name']}.*")
                    if not p.name.endswith(".md"))
        out.append((row["name"], path, scale))
    return out


def write_catalog(folder: Path, names: list[str] | None = None) -> Path:
    """The shared meshes (or those named) as ``folder/shared.yaml``; returns its path."""
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["catalog: shared-meshes",
             "description: The YCB scans and other meshes of ../shared/meshes, at the scales of "
             "its catalog.csv.",
             "objects:"]
    for name, path, scale in shared_meshes():
        if names and name not in names:
            continue
        shutil.copy(path, folder / path.name)
        lines += [f"  - name: {name}", f"    mesh: {{path: {path.name}, scale: {scale:g}}}"]
    out = folder / "shared.yaml"
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return out


if __name__ == "__main__":
    print(write_catalog(Path(sys.argv[1])))
