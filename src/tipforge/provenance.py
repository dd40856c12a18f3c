"""Content digests: what a result was computed from.

The pipeline reuses finished work when a step's inputs and code are unchanged. "Unchanged" is
decided here, by value, not by name: a file is its bytes (a catalog object's mesh edited in
place is new input), a dataclass is its fields, an array is its dtype, shape and bytes, and the
code is every source file of the ``tipforge`` package (a fix in the planner invalidates every
plan, which the source of the calling task alone would not notice).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

_PACKAGE = Path(__file__).resolve().parent


def file_digest(path: str | Path) -> str:
    """sha256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


#: Modules that present results but compute none: editing them keeps every cached result.
PRESENTATION_MODULES = frozenset({"cli.py"})


@lru_cache(maxsize=1)
def code_digest() -> str:
    """sha256 over the source of every computing module of the ``tipforge`` package (path and
    bytes): all but :data:`PRESENTATION_MODULES`."""
    h = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        if str(path.relative_to(_PACKAGE)) in PRESENTATION_MODULES:
            continue
        h.update(str(path.relative_to(_PACKAGE)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _canonical(value: Any) -> Any:
    """A JSON-able form of ``value`` in which equal inputs are equal."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {"__type__": type(value).__qualname__,
                **{f.name: _canonical(getattr(value, f.name))
                   for f in dataclasses.fields(value) if f.compare}}
    if isinstance(value, Path):
        return {"__file__": file_digest(value)} if value.is_file() else {"__path__": str(value)}
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        return {"__array__": [str(a.dtype), list(a.shape),
                              hashlib.sha256(a.tobytes()).hexdigest()]}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"Expected inputs made of dataclasses, paths, arrays, mappings, sequences "
                    f"and scalars, got {type(value).__name__}")


def input_digest(*values: Any) -> str:
    """sha256 of the canonical form of ``values`` (files by content, see the module doc)."""
    text = json.dumps([_canonical(v) for v in values], sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()
