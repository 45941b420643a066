"""Who may use the daemon: the credentials it knows and whether it is open.

The daemon is *protected* when an admin token is set or any API key was ever created (a
revoked one counts); otherwise it is *open*: every request is allowed, and ``roomrec serve``
keeps it on loopback (:func:`exposure_problem`).

A key's scrypt hash is checked once; the daemon then remembers that the key matched and reads
its row again (revoked?) at most every ``recheck_s`` seconds, so a revocation takes effect
within that time, and most requests touch neither the database nor scrypt.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from service.domain import Role
from service.settings import Settings
from service.store import Store, prefix_of, secret_matches

LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
TOUCH_EVERY_S = 60.0  # how often a key's last_used_at is written, at most


def is_loopback(host: str) -> bool:
    """Whether a listen address is loopback only (``0.0.0.0`` and ``::`` are not)."""
    host = host.strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def exposure_problem(
    settings: Settings, *, insecure: bool, has_keys: Callable[[], bool]
) -> str | None:
    """Why the daemon must not serve on ``settings.host``, or None when it may.

    An open daemon (no key, no admin token) may serve on loopback only, unless ``insecure``;
    ``has_keys`` (whether the database has a key) is called only when that matters.
    """
    if is_loopback(settings.host) or insecure or settings.admin_token is not None:
        return None
    if has_keys():
        return None
    return (
        f"refusing to serve on {settings.host}: no API key and no admin token, so anyone who "
        "can reach the port could change the world model. Create a key first:\n"
        "  roomrec keys create --db PATH (or --db-url URL) --role admin --name NAME\n"
        "or set ROOMREC_ADMIN_TOKEN, or serve on 127.0.0.1, or pass --insecure to serve "
        "openly anyway."
    )


@dataclass
class _Checked:
    """A key whose secret matched its stored hash: its row as last read."""

    key_id: int
    role: Role | None  # None: revoked or gone
    checked_at: float
    touched_at: float


class Access:
    """The daemon's credentials: the admin token and the API keys in the store.

    Parameters
    ----------
    store : Store
        Where the keys are.
    admin_token : str or None
        The ``ROOMREC_ADMIN_TOKEN`` (an admin credential), if set.
    recheck_s : float
        How long a checked key is trusted before its row is read again, seconds.
    monotonic : callable, optional
        The clock of the caches (tests).
    """

    def __init__(
        self,
        store: Store,
        *,
        admin_token: str | None,
        recheck_s: float,
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        self.store = store
        self._admin_token = admin_token.encode() if admin_token else None
        self.recheck_s = recheck_s
        self._now = monotonic
        self._lock = threading.Lock()
        self._protected = self._admin_token is not None
        self._open_checked_at = -float("inf")
        self._checked: dict[bytes, _Checked] = {}

    # ---- open or protected -----------------------------------------------------------

    def protected_is_known(self) -> bool:
        """Whether :meth:`protected` answers without reading the database."""
        return self._protected or self._now() - self._open_checked_at < self.recheck_s

    def protected(self) -> bool:
        """Whether requests need a credential (once true, true for good: keys are never
        deleted, only revoked)."""
        if not self.protected_is_known():
            self._protected = self.store.has_keys()
            self._open_checked_at = self._now()
        return self._protected

    # ---- a credential's role ---------------------------------------------------------

    def role_is_known(self, secret: str) -> bool:
        """Whether :meth:`role_of` answers without reading the database or hashing."""
        if self._is_admin_token(secret):
            return True
        checked = self._checked.get(_digest(secret))
        return checked is not None and self._now() - checked.checked_at < self.recheck_s

    def role_of(self, secret: str) -> Role | None:
        """The role of ``secret`` (an API key or the admin token); None when it is neither
        or the key was revoked."""
        if self._is_admin_token(secret):
            return "admin"
        digest = _digest(secret)
        now = self._now()
        with self._lock:
            checked = self._checked.get(digest)
        if checked is not None and now - checked.checked_at < self.recheck_s:
            return checked.role
        checked = self._check(secret, checked, now)
        if checked is None:
            return None
        if checked.role is not None and now - checked.touched_at >= TOUCH_EVERY_S:
            self.store.touch_key(checked.key_id)
            checked.touched_at = now
        with self._lock:
            self._checked[digest] = checked
        return checked.role

    def _check(self, secret: str, known: _Checked | None, now: float) -> _Checked | None:
        """Read the key's row again; verify the hash unless this secret matched it before."""
        for record, stored_hash in self.store.keys_with_prefix(prefix_of(secret)):
            if known is not None and known.key_id == record.id:
                matched = True  # the same row the secret matched before (hashes never change)
            else:
                matched = secret_matches(secret, stored_hash)
            if matched:
                role = None if record.revoked_at is not None else record.role
                touched = known.touched_at if known is not None else -float("inf")
                return _Checked(record.id, role, now, touched)
        return None

    def _is_admin_token(self, secret: str) -> bool:
        return self._admin_token is not None and hmac.compare_digest(
            secret.encode(), self._admin_token
        )


def _digest(secret: str) -> bytes:
    """What the caches remember a secret by (never the secret itself)."""
    return hashlib.sha256(secret.encode()).digest()
