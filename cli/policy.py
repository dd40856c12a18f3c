"""The error policy of every command: bad input in one line (exit 2), the machine's own faults
in one line (exit 1), bugs with their traceback (exit 1)."""

from __future__ import annotations

import errno
import os
import traceback
from collections.abc import Iterator
from contextlib import contextmanager

import typer

from tipforge.errors import ENVIRONMENT_ERRNOS, EnvironmentFault, TipforgeError


class CommandExit(Exception):
    """A command's end with a code and a last line (raised inside :func:`command`)."""

    def __init__(self, code: int, line: str) -> None:
        super().__init__(line)
        self.code, self.line = code, line




@contextmanager
def command() -> Iterator[None]:
    """The error policy of every command: bad input in one line (exit 2), bugs with their
    traceback (exit 1)."""
    try:
        yield
    except CommandExit as done:
        typer.echo(f"tipforge: error: {done.line}", err=True)
        raise typer.Exit(code=done.code) from None
    except TipforgeError as exc:
        typer.echo(f"tipforge: error: {exc}", err=True)
        raise typer.Exit(code=2) from None
    except typer.Exit:
        raise
    except EnvironmentFault as exc:
        typer.echo(f"tipforge: error: {exc}", err=True)
        raise typer.Exit(code=1) from None
    except OSError as exc:
        if exc.errno not in ENVIRONMENT_ERRNOS:
            typer.echo(traceback.format_exc(), err=True, nl=False)
            raise typer.Exit(code=1) from None
        # not a bug and not bad input: the machine's own state (a full disk, a read-only or
        # forbidden place); files already stored are intact (every write is atomic) and the
        # next command finds the run interrupted
        verb = " writing" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else ":"
        where = f"{verb} {exc.filename}" if exc.filename else ""
        typer.echo(f"tipforge: error: {exc.strerror or os.strerror(exc.errno or 0)}{where}",
                   err=True)
        raise typer.Exit(code=1) from None
    except Exception:
        typer.echo(traceback.format_exc(), err=True, nl=False)
        raise typer.Exit(code=1) from None

