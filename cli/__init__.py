"""The ``tipforge`` command line: the top floor, above the flows, the tasks, the report and the
core, and imported by none of them.

``import cli`` never loads Prefect: commands that run flows import them inside the command,
after :func:`cli.session.prefect_environment` has set Prefect's settings (offline, quiet
console, database inside the project). Whatever a run records (its manifest, its report) the
flows do, so the command line and a served deployment cannot drift; the command line builds
the run configuration once (:mod:`tipforge.app.run_config`: a ``--config`` file, the options given
over it), checks it before any run directory exists, reserves the directory, runs the flow on
it and prints what it made.

Errors (:mod:`cli.policy`): tipforge's own (:class:`tipforge.errors.TipforgeError`) are bad
input, printed as one line naming the object, the field and the value, exit 2; anything else
is a bug, printed with its traceback, exit 1. A run that finished with some failed plans exits
1 with one line.
"""

from __future__ import annotations

import sys

from cli.app import app

# isort: off
# each module registers its commands on the app, in the order `tipforge --help` lists them
from cli import stages  # noqa: F401
from cli import analysis, files, service  # noqa: F401
# isort: on

__all__ = ["app", "main"]


def main() -> None:
    """Entry point of the ``tipforge`` script."""
    sys.exit(app(prog_name="tipforge", standalone_mode=True))
