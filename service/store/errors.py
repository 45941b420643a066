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


class JobBusy(Conflict):
    """A job already runs (in this daemon or another on the database): answered 409.

    Parameters
    ----------
    job : str
        The job's name.
    holder : str or None
        Who runs it (``host:pid:daemon/run``), when known.
    """

    def __init__(self, job: str, holder: str | None) -> None:
        self.job, self.holder = job, holder
        who = f"held by {holder}" if holder else "held by another daemon"
        super().__init__(
            f"job {job} is already running ({who}); one run at a time: try again when it "
            "is done (GET /v1/admin/stats shows the last runs)"
        )
