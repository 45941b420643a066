"""The domain's exceptions, raised by the store, the pipeline and the input checks alike.

The API answers each with its text as the ``detail`` (``service.api.errors``).
"""

from __future__ import annotations


class NotFound(LookupError):
    """An id that does not exist (answered 404)."""


class Invalid(ValueError):
    """A request that refers to something that cannot be used (answered 422)."""


class Conflict(RuntimeError):
    """A request that clashes with what is stored (answered 409)."""


class VersionConflict(RuntimeError):
    """A room changed between reading its model and writing the update: retry."""
