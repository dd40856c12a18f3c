"""A guard that stops the command's API server when the command is gone, however it went.

Prefect starts its ephemeral API server with a plain ``subprocess.Popen`` and stops it from an
``atexit`` hook, which ``kill -9`` (or the out-of-memory killer) skips: the server is re-parented
to PID 1 and keeps a core busy and a port open. The guard is a second child of the command, in a
session of its own (a terminal's Ctrl-C does not reach it), that watches its parent: once the
parent is gone (``os.getppid()`` changes on re-parenting, so a reused PID cannot fool it) it
stops the server, SIGTERM then SIGKILL, and exits. It kills only the process it was given (or,
started before the server, the parent's child it found running Prefect's server: the command
may be killed while the server starts, 10-20 s here), and only while that process is still
the server it was started for.

    python -I flows/guard.py PARENT_PID [SERVER_PID]
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

#: How often the guard looks at its parent (s): the longest an orphaned server runs.
POLL_S = 0.2
#: Grace between SIGTERM and SIGKILL (s).
TERM_GRACE_S = 5.0


def _is_server(pid: int, marker: str) -> bool:
    try:
        return marker in Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
    except OSError:  # gone, or no /proc (then os.kill(pid, 0) decides)
        try:
            os.kill(pid, 0)
        except OSError:
            return False
        return not Path("/proc").is_dir()


def stop(pid: int, marker: str = "uvicorn") -> None:
    """SIGTERM the server ``pid``, then SIGKILL it if it is still there after the grace."""
    if not _is_server(pid, marker):
        return
    os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + TERM_GRACE_S
    while time.monotonic() < deadline:
        if not _is_server(pid, marker):
            return
        time.sleep(POLL_S)
    if _is_server(pid, marker):
        os.kill(pid, signal.SIGKILL)


#: What only the command's Prefect API server has on its command line.
SERVER_MARKER = "prefect.server.api.server:create_app"


#: How often the guard looks for the server among its parent's children while the server
#: starts (s): one small /proc read each time, so a command killed a moment after it spawned
#: the server still has it found.
SEARCH_S = 0.02


def _children(parent: int) -> list[int]:
    """The processes ``parent``'s threads started (the kernel's children lists in /proc)."""
    out: list[int] = []
    for task in Path(f"/proc/{parent}/task").glob("*/children"):
        try:
            out.extend(int(pid) for pid in task.read_text().split())
        except (OSError, ValueError):
            continue
    return out


def _orphaned_servers(group: int) -> list[int]:
    """Prefect servers re-parented away from the dead parent that are still in its process
    group (the server shares the command's group: Popen keeps it), and whose new parent is
    not in that group (init or a subreaper; a sibling command of the same shell pipeline
    keeps its own server): the fallback where the parent died before the guard saw its
    server."""
    out = []
    for entry in Path("/proc").glob("[0-9]*"):
        ppid, pgid = _parent_and_group(entry)
        if (pgid == group and _parent_and_group(Path(f"/proc/{ppid}"))[1] != group
                and _is_server(int(entry.name), SERVER_MARKER)):
            out.append(int(entry.name))
    return out


def _parent_and_group(entry: Path) -> tuple[int, int]:
    """(parent pid, process group) of the process at /proc ``entry``; (-1, -1) if gone."""
    try:
        stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        return int(stat[1]), int(stat[2])
    except (OSError, IndexError, ValueError):
        return -1, -1


def watch(parent: int, server: int | None) -> None:
    """Wait for the parent to go, then stop ``server``; without one, the parent's child that
    is Prefect's server, found while the parent lives (else, in the parent's process group
    once it is gone)."""
    try:
        group = os.getpgid(parent)
    except OSError:
        group = -1
    while os.getppid() == parent:
        if server is None:
            server = next((c for c in _children(parent) if _is_server(c, SERVER_MARKER)), None)
        time.sleep(SEARCH_S if server is None else POLL_S)
    for pid in [server] if server is not None else _orphaned_servers(group):
        stop(pid, SERVER_MARKER)


def main() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = int(sys.argv[1])
    watch(parent, int(sys.argv[2]) if len(sys.argv) > 2 else None)


if __name__ == "__main__":
    main()
