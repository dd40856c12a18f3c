"""The ``tipforge`` command group: its error style for bad options, and its sub-groups."""

from __future__ import annotations

import sys
from typing import Any

import typer
from typer.core import TyperGroup


class _OneLineErrors(TyperGroup):
    """Typer's command group, except that a bad option value or a usage error (click's
    ``UsageError``: a value that does not parse, an unknown option) is one line,
    ``tipforge: error: ...``, exit 2, like every other bad input (not a usage box)."""

    def main(self, *args: Any, **kwargs: Any) -> Any:
        from typer.exceptions import TyperException

        if not kwargs.get("standalone_mode", True):
            return super().main(*args, **kwargs)
        try:
            # not standalone: click's errors come here instead of into a usage box, and a
            # command's typer.Exit comes back as its code
            code = super().main(*args, **{**kwargs, "standalone_mode": False})
        except TyperException as exc:  # click's UsageError and its kin (typer vendors click)
            ctx = getattr(exc, "ctx", None)
            if type(exc).__name__ == "NoArgsIsHelpError" and ctx is not None:
                typer.echo(ctx.get_help())
            else:
                typer.echo(f"tipforge: error: {exc.format_message()}", err=True)
            sys.exit(getattr(exc, "exit_code", 2))
        except typer.Abort:
            typer.echo("tipforge: error: aborted", err=True)
            sys.exit(130)
        sys.exit(code if isinstance(code, int) else 0)


app = typer.Typer(no_args_is_help=True, add_completion=False, cls=_OneLineErrors,
                  help="Design robot fingertips on contact primitives and plan grasps on them.")
catalog_app = typer.Typer(no_args_is_help=True, help="Catalog files: check them.")
app.add_typer(catalog_app, name="catalog")
config_app = typer.Typer(no_args_is_help=True,
                         help="Run configurations: check a file, show a run's.")
app.add_typer(config_app, name="config")
