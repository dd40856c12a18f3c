"""Atomic file writes: the one way tipforge writes a file a reader may open.

The content goes to a temporary file with a unique name in the target's directory (so two
writers never share it), is flushed to disk, and is renamed onto the target (``os.replace`` is
atomic on POSIX): a reader sees the old file or the new one, never half of either, and a crash or
a full disk leaves the old file and no temporary behind.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def write_atomic(path: str | Path, write: Callable[[Path], object], mode: int = 0o644) -> Path:
    """Write ``path`` atomically: ``write(tmp)`` fills a temporary file beside it, which is then
    fsynced and renamed onto ``path``. On any exception the temporary file is removed and the
    exception propagates; ``path`` keeps its old content. Returns ``path``."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        os.chmod(tmp, mode)  # mkstemp makes 0600; run files are for every reader of the run
        write(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.filename is None and exc.errno is not None:  # a write's ENOSPC names no file
            raise type(exc)(exc.errno, exc.strerror, str(target)) from exc
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target


def write_text(path: str | Path, text: str) -> Path:
    """:func:`write_atomic` of a UTF-8 text."""
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def write_bytes(path: str | Path, data: bytes) -> Path:
    """:func:`write_atomic` of bytes."""
    return write_atomic(path, lambda tmp: tmp.write_bytes(data))
