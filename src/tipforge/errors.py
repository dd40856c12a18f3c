"""Exceptions of tipforge. All are ``ValueError`` subclasses: bad input, named precisely."""

from __future__ import annotations


class TipforgeError(ValueError):
    """Base class: the input was wrong; the message names what, where, and the value."""


class GeometryError(TipforgeError):
    """A mesh, point cloud, normal or direction that cannot be used."""


class ContactAreaError(TipforgeError):
    """A contact area that cannot be extracted or compared (for example too few points)."""


class CatalogError(TipforgeError):
    """A catalog file that does not follow the schema; names the file, entry and key."""


class StoreError(TipforgeError):
    """A table that does not follow its schema, or a run directory that cannot be written."""


class EnvironmentFault(Exception):
    """The machine the command runs on failed it (a service that does not start, a full
    disk): not bad input and not a bug; the command line says it in one line, exit 1."""
