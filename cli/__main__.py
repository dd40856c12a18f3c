"""``python -m cli``: the ``tipforge`` command line."""

from cli import main

main()
