"""Progress of long steps: every flow reports ``(stage, done, total, message)`` here. It goes to
the flow run's log (the Prefect UI) and to any listener, e.g. the command line's progress bars.
"""

from __future__ import annotations

from collections.abc import Callable

from prefect.logging import get_run_logger

Listener = Callable[[str, int, int, str], None]
_listeners: list[Listener] = []


def subscribe(listener: Listener) -> None:
    _listeners.append(listener)


def unsubscribe(listener: Listener) -> None:
    if listener in _listeners:
        _listeners.remove(listener)


def step(stage: str, done: int, total: int, message: str = "") -> None:
    """Report that ``done`` of ``total`` items of ``stage`` are finished."""
    get_run_logger().info("%s %d/%d %s", stage, done, total, message)
    for listener in list(_listeners):
        listener(stage, done, total, message)
