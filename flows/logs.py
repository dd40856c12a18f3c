"""The console log handler of every tipforge command (``PREFECT_LOGGING_HANDLERS_CONSOLE_CLASS``
names it, so Prefect's own logging configuration installs it, in the command and in workers).
"""

from __future__ import annotations

import copy
import logging

from prefect.logging.handlers import PrefectConsoleHandler

from tipforge.errors import TipforgeError, is_environment_fault


class ConsoleHandler(PrefectConsoleHandler):
    """Prefect's console handler, except that a :class:`TipforgeError` is shown as its one-line
    message: it is bad input whose message names the object, the field and the value, and its
    traceback adds nothing for a user; so is a fault of the machine (a full disk, a read-only
    or forbidden place: :func:`tipforge.errors.is_environment_fault`). Every other exception (a
    bug) keeps its traceback, and the API handler, so the Prefect UI, keeps every traceback."""

    def format(self, record: logging.LogRecord) -> str:
        exc = record.exc_info[1] if record.exc_info else None
        if isinstance(exc, TipforgeError) or is_environment_fault(exc):
            record = copy.copy(record)
            record.exc_info, record.exc_text = None, None
        return super().format(record)
