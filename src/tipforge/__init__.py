"""tipforge: fingertip surface design on contact primitives and grasp planning on them.

An implementation of Song, Wang and Hang, "Fingertip Surface Optimization for Robust Grasping
on Contact Primitives", IEEE RA-L 2018. The core (this package) never imports Prefect; the
orchestration lives in the ``flows`` and ``tasks`` packages of the same distribution.

The public API, what a script uses (``from tipforge import plan, design, load_catalog``), is
the names in ``__all__``; :mod:`tipforge._api` lists them by the pipeline's steps.

Each name is imported from its module on first use (PEP 562): ``import tipforge`` loads no
numerical library, and a task's cache key, which follows the imports a module's source makes
and reaches this ``__init__`` from every module, does not take in the whole core.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: Each public name and the module that defines it (:mod:`tipforge._api`, by name: see there).
_PUBLIC: dict[str, str] = importlib.import_module("tipforge._api").PUBLIC

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str) -> object:
    # by name, not an import statement: the tasks' cache keys follow the imports a module's
    # source makes, and every module reaches this package's __init__
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'tipforge' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once imported, found without this hook
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_PUBLIC})
