"""The cache policy of every compute task: its result is reused when its inputs (by content,
see :mod:`tipforge.provenance`), its own source and the source of the ``tipforge`` package are
unchanged. Results persist in Prefect's result storage (``$PREFECT_HOME/storage`` by default,
``PREFECT_LOCAL_STORAGE_PATH`` to move it; a Dask cluster on several machines needs it on a
shared file system), so a re-run, or a run started again after a crash, reuses finished work.

``run_id`` is not part of the key: it only records which run computed a row.
"""

from __future__ import annotations

import inspect
from typing import Any

from prefect.context import TaskRunContext

from tipforge.provenance import code_digest, input_digest

#: Parameters that say where or for whom a result is computed, not what it is.
UNKEYED = frozenset({"run_id"})


def content_key(context: TaskRunContext, parameters: dict[str, Any]) -> str:
    """``<task name>-<sha256 of task source, package source and keyed inputs>``."""
    fn = context.task.fn
    keyed = {k: v for k, v in parameters.items() if k not in UNKEYED}
    return f"{context.task.name}-{input_digest(inspect.getsource(fn), code_digest(), keyed)}"


#: Options shared by the compute tasks: deterministic, so no retries (a failure is the input's
#: fault and would fail again), cached and persisted as above.
COMPUTE: dict[str, Any] = {"cache_key_fn": content_key, "persist_result": True, "retries": 0}
