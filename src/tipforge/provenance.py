"""Content digests: what a result was computed from.

The pipeline reuses finished work when a step's inputs and code are unchanged. "Unchanged" is
decided here, by value, not by name: a file is its bytes (a catalog object's mesh edited in
place is new input), a dataclass is its fields, an array is its dtype, shape and bytes, an Arrow
table its schema and values (its Arrow IPC stream, which carries both), and the
code is the source of every module a step reaches through its imports (:func:`reach`): a fix in
the planner invalidates every plan, which the source of the calling task alone would not notice,
while an edit of the report's summaries keeps them.
"""

from __future__ import annotations

import ast
import dataclasses
import hashlib
import importlib.util
import json
import threading
import types
from collections.abc import Iterable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

_PACKAGE = Path(__file__).resolve().parent


def file_digest(path: str | Path) -> str:
    """sha256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


_PARSE_LOCK = threading.Lock()

#: The project's own packages: their modules count as the code a step runs.
PROJECT_PACKAGES = ("tipforge", "tasks", "flows", "reports")


@cache
def _package_dir(top: str) -> Path | None:
    """The directory of a top-level project package (found without importing it)."""
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


@cache
def module_file(module: str) -> Path | None:
    """The source file of a project module (None for anything else), found on disk without
    importing anything: a cache key is computed in worker threads, where an import of a module
    another thread is importing could see it half-initialised."""
    top, *rest = module.split(".")
    if top not in PROJECT_PACKAGES:
        return None
    base = _package_dir(top)
    if base is None:
        return None
    for candidate in (base.joinpath(*rest, "__init__.py"),
                      base.joinpath(*rest[:-1], f"{rest[-1]}.py") if rest else None):
        if candidate is not None and candidate.is_file():
            return candidate
    return None


@cache
def _imports(module: str) -> tuple[str, ...]:
    """The project modules ``module`` imports anywhere in its source (at the top or inside a
    function: a lazy import runs when the function does)."""
    path = module_file(module)
    if path is None:
        return ()
    with _PARSE_LOCK:  # CPython 3.11's ast.parse is not thread-safe ("AST constructor
        tree = ast.parse(path.read_text(encoding="utf-8"))  # recursion depth mismatch")
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                prefix = ".".join(parts[:len(parts) - node.level + 1])
                base = f"{prefix}.{base}" if base else prefix
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)  # submodules
    return tuple(sorted(m for m in found if module_file(m) is not None))


def reach(modules: Iterable[str]) -> tuple[str, ...]:
    """Every project module the given ones reach through imports, themselves included (the
    parents of a package module too: importing ``tipforge.x`` runs ``tipforge/__init__.py``)."""
    todo = [m for m in modules if module_file(m) is not None]
    seen: set[str] = set()
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        parts = m.split(".")
        todo.extend(".".join(parts[:i]) for i in range(1, len(parts)))
        todo.extend(_imports(m))
    return tuple(sorted(m for m in seen if module_file(m) is not None))


def source_digest(modules: Iterable[str]) -> str:
    """sha256 over the name and source of every module in ``modules``."""
    h = hashlib.sha256()
    for m in sorted(set(modules)):
        path = module_file(m)
        if path is None:
            continue
        h.update(m.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def function_modules(fn: Any) -> tuple[str, ...]:
    """The project modules a function uses: its own module and every module, function or class
    of the project it names (``designing.object_area_table`` names the module ``designing``)."""
    out = {fn.__module__}
    names: set[str] = set()
    code_objects = [fn.__code__]
    while code_objects:
        code = code_objects.pop()
        names.update(code.co_names)
        code_objects.extend(c for c in code.co_consts if isinstance(c, types.CodeType))
    for name in names:
        value = fn.__globals__.get(name)
        if isinstance(value, types.ModuleType):
            out.add(value.__name__)
        elif value is not None and getattr(value, "__module__", None):
            out.add(value.__module__)
    return tuple(sorted(m for m in out if module_file(m) is not None))


def code_digest(fn: Any) -> str:
    """The digest of the code ``fn`` runs: the source of every project module it reaches
    (:func:`function_modules`, then :func:`reach`)."""
    return source_digest(reach(function_modules(fn)))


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
    if isinstance(value, pa.Table):
        return {"__table__": _table_digest(value)}
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"Expected inputs made of dataclasses, paths, arrays, tables, mappings, "
                    f"sequences and scalars, got {type(value).__name__}")


def _table_digest(table: pa.Table) -> str:
    """sha256 of an Arrow table's IPC stream: its schema (with metadata) and its values,
    independent of how its columns are chunked."""
    sink = pa.BufferOutputStream()
    combined = table.combine_chunks()
    with pa.ipc.new_stream(sink, combined.schema) as writer:
        writer.write_table(combined)
    return hashlib.sha256(sink.getvalue().to_pybytes()).hexdigest()


def input_digest(*values: Any) -> str:
    """sha256 of the canonical form of ``values`` (files by content, see the module doc)."""
    text = json.dumps([_canonical(v) for v in values], sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()
