"""Compare the tables of two run directories: are their results the same?

    python scripts/compare_runs.py RUN_A RUN_B

Every Parquet table of the runs (``tipforge.app.store.SCHEMAS``) is read, its rows sorted by their
keys, and compared value by value, leaving out the columns that say where, when or how fast a
result was computed rather than what it is (``run_id``, ``seconds``). Prints one line per table
and exits 0 when every table is identical, 1 otherwise.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from tipforge.app import store

#: Columns that describe the computation, not its result.
VOLATILE = {"run_id", "seconds"}
#: Row keys per table (every table's rows are sorted by them before comparing).
KEYS = {"contact_areas": ["area_id"], "differences": ["i", "j"], "elbow": ["k"],
        "primitives": ["area_id"], "fingertips": ["fingertip"],
        "design_residuals": ["area_id", "fingertip", "surface"], "plans": ["object", "pair"],
        "plan_points": ["object", "pair", "level"], "stability": ["object", "pair", "direction"],
        "robustness": ["object", "pair"], "physics_check": ["object", "pair", "direction"],
        "coverage": ["object", "pair"], "recommendation": ["question", "mounts", "prints",
                                                           "method"],
        "sweep": ["k", "prints"]}


def _frame(run: Path, name: str) -> pd.DataFrame | None:
    if not (run / f"{name}.parquet").is_file():
        return None
    df = store.read_table(run, name).to_pandas()
    df = df[[c for c in df.columns if c not in VOLATILE]]
    return df.sort_values(KEYS[name], kind="stable").reset_index(drop=True)


def _same(a: object, b: object) -> bool:
    """Equal values, element by element through nested arrays and lists (NaN equals NaN)."""
    nested = (np.ndarray, list, tuple)
    if isinstance(a, nested) or isinstance(b, nested):
        if not (isinstance(a, nested) and isinstance(b, nested)) or len(a) != len(b):
            return False
        return all(_same(x, y) for x, y in zip(a, b, strict=True))
    if a is None or b is None:
        return a is None and b is None
    if isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b):
        return True
    return bool(a == b)


def compare(a: Path, b: Path) -> list[str]:
    """One line per table of the two runs; a line starting "differs" for each difference."""
    lines = []
    for name in store.SCHEMAS:
        fa, fb = _frame(a, name), _frame(b, name)
        if fa is None and fb is None:
            continue
        if fa is None or fb is None:
            lines.append(f"differs  {name}: only in {'the second' if fa is None else 'the first'}")
            continue
        if len(fa) != len(fb) or list(fa.columns) != list(fb.columns):
            lines.append(f"differs  {name}: {len(fa)} rows × {list(fa.columns)} against "
                         f"{len(fb)} rows × {list(fb.columns)}")
            continue
        bad = [(c, i) for c in fa.columns for i in range(len(fa))
               if not _same(fa[c].iloc[i], fb[c].iloc[i])]
        if bad:
            column, row = bad[0]
            lines.append(f"differs  {name}: {len(bad)} values, first {column!r} of row {row}: "
                         f"{fa[column].iloc[row]!r} against {fb[column].iloc[row]!r}")
        else:
            lines.append(f"same     {name}: {len(fa)} rows")
    return lines


def main() -> None:
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    lines = compare(Path(sys.argv[1]), Path(sys.argv[2]))
    print("\n".join(lines))
    sys.exit(1 if any(line.startswith("differs") for line in lines) else 0)


if __name__ == "__main__":
    main()
