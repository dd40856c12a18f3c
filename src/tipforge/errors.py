"""Exceptions of tipforge. All are ``ValueError`` subclasses: bad input, named precisely."""

from __future__ import annotations

import errno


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


#: Errors of the machine a command runs on, said in one line instead of a traceback: a full
#: disk or quota, a read-only file system, no permission.
ENVIRONMENT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES,
                                errno.EPERM})


def is_environment_fault(exc: BaseException | None) -> bool:
    """Whether ``exc`` is the machine's fault (:class:`EnvironmentFault`, or an ``OSError`` of
    :data:`ENVIRONMENT_ERRNOS`): not bad input, not a bug."""
    return isinstance(exc, EnvironmentFault) or (
        isinstance(exc, OSError) and exc.errno in ENVIRONMENT_ERRNOS)
