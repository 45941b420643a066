"""What the daemon was built from: the package version, the Python, the git commit if known."""

from __future__ import annotations

import functools
import platform
import re
import subprocess
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

UNKNOWN = "unknown"
COMMIT = re.compile(r"[0-9a-f]{40}([0-9a-f]{24})?")  # SHA-1 or SHA-256
# The source checkout the service package runs from, when it does (an editable install):
# the directory holding pyproject.toml next to the package.
CHECKOUT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class BuildInfo:
    """``version`` of the roomrec distribution, ``python`` (e.g. ``3.11.7``) and ``git_sha``
    (the commit, or ``unknown``)."""

    version: str
    python: str
    git_sha: str


def build_info(git_sha: str | None = None) -> BuildInfo:
    """This process's build; ``git_sha`` when given (``ROOMREC_GIT_SHA``, set by an image
    build), else the checkout's commit when the package runs from one, else ``unknown``."""
    return BuildInfo(
        version=_version(),
        python=platform.python_version(),
        git_sha=git_sha or _checkout_sha(),
    )


@functools.cache
def _version() -> str:
    try:
        return metadata.version("roomrec")
    except metadata.PackageNotFoundError:
        return UNKNOWN


@functools.cache
def _checkout_sha() -> str:
    """``git rev-parse HEAD`` of the checkout the package runs from (once per process);
    ``unknown`` for an installed wheel, without git, or on any failure."""
    if not (CHECKOUT / "pyproject.toml").is_file():
        return UNKNOWN
    try:
        done = subprocess.run(
            ["git", "-C", str(CHECKOUT), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return UNKNOWN
    sha = done.stdout.strip()
    return sha if done.returncode == 0 and COMMIT.fullmatch(sha) else UNKNOWN
