"""API keys: created, listed, revoked, and looked up by their prefix to authenticate.

A key is ``rr_`` and 32 random bytes, url-safe base64 (43 characters). The database keeps
its first :data:`PREFIX_CHARS` characters (``prefix``, to find it by; not enough to guess the
rest) and a salted scrypt hash of the whole key, never the key.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import secrets
from typing import cast

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from service.domain import ROLES, Role
from service.store import tables as t
from service.store.base import StoreBase
from service.store.errors import Conflict, Invalid, NotFound
from service.store.records import KeyRecord

KEY_START = "rr_"
PREFIX_CHARS = 11  # "rr_" and 8 characters (48 of the key's 256 random bits)
# scrypt cost: 16 MiB and about 40 ms a hash on the development machine (the daemon checks a
# key's hash once, then remembers that it matched).
SCRYPT_N, SCRYPT_R, SCRYPT_P = 2**14, 8, 1


def new_secret() -> str:
    """A fresh key: ``rr_`` and 32 random bytes, url-safe base64."""
    return KEY_START + secrets.token_urlsafe(32)


def prefix_of(secret: str) -> str:
    """The non-secret start of a key, stored to find its row."""
    return secret[:PREFIX_CHARS]


def _b64(data: bytes) -> str:
    return base64.urlsafe_b64encode(data).decode().rstrip("=")


def _unb64(text: str) -> bytes:
    return base64.urlsafe_b64decode(text + "=" * (-len(text) % 4))


def hash_secret(secret: str, *, salt: bytes | None = None) -> str:
    """``scrypt$N$r$p$salt$hash`` of ``secret`` (a fresh 16-byte salt unless given)."""
    salt = secrets.token_bytes(16) if salt is None else salt
    digest = hashlib.scrypt(
        secret.encode(), salt=salt, n=SCRYPT_N, r=SCRYPT_R, p=SCRYPT_P, dklen=32
    )
    return f"scrypt${SCRYPT_N}${SCRYPT_R}${SCRYPT_P}${_b64(salt)}${_b64(digest)}"


def secret_matches(secret: str, stored: str) -> bool:
    """Whether ``secret`` hashes to ``stored`` (an output of :func:`hash_secret`)."""
    try:
        scheme, n, r, p, salt, digest = stored.split("$")
        if scheme != "scrypt":
            return False
        got = hashlib.scrypt(
            secret.encode(), salt=_unb64(salt), n=int(n), r=int(r), p=int(p), dklen=32
        )
    except ValueError:
        return False
    return hmac.compare_digest(got, _unb64(digest))


def _record(row: t.ApiKey) -> KeyRecord:
    return KeyRecord(
        id=row.id,
        name=row.name,
        role=cast(Role, row.role),
        prefix=row.prefix,
        created_at=row.created_at,
        last_used_at=row.last_used_at,
        revoked_at=row.revoked_at,
    )


class KeyStore(StoreBase):
    """The API keys (table ``api_keys``)."""

    def create_key(self, name: str, role: str) -> tuple[KeyRecord, str]:
        """Store a new key named ``name`` with ``role``; the record and the key itself (the
        only time it is known: only its hash is stored)."""
        if role not in ROLES:
            raise Invalid(f"role {role!r} does not exist; use one of {', '.join(ROLES)}")
        if not name.strip():
            raise Invalid("a key needs a name (who or what uses it), e.g. --name robot-7")
        secret = new_secret()
        row = t.ApiKey(
            name=name,
            role=role,
            prefix=prefix_of(secret),
            hash=hash_secret(secret),
            created_at=self.clock(),
        )
        try:
            with self.writing() as s:
                if s.scalar(select(t.ApiKey.id).where(t.ApiKey.name == name)) is not None:
                    raise Conflict(f"a key named {name!r} exists; choose another name")
                s.add(row)
                s.flush()
                return _record(row), secret
        except IntegrityError as exc:
            raise Conflict(f"a key named {name!r} exists; choose another name") from exc

    def list_keys(self) -> list[KeyRecord]:
        """Every key, revoked ones too, oldest first."""
        with self.reading() as s:
            return [_record(r) for r in s.scalars(select(t.ApiKey).order_by(t.ApiKey.id))]

    def revoke_key(self, name: str) -> KeyRecord:
        """Revoke the key named ``name`` (it stays listed); revoking twice keeps the first
        time."""
        with self.writing() as s:
            row = s.scalar(select(t.ApiKey).where(t.ApiKey.name == name))
            if row is None:
                raise NotFound(f"no key is named {name!r}; roomrec keys list shows the keys")
            if row.revoked_at is None:
                row.revoked_at = self.clock()
            return _record(row)

    def has_keys(self) -> bool:
        """Whether any key was ever created (a revoked one counts: revoking the last key
        locks the daemon rather than opening it)."""
        with self.reading() as s:
            return s.scalar(select(t.ApiKey.id).limit(1)) is not None

    def keys_with_prefix(self, prefix: str) -> list[tuple[KeyRecord, str]]:
        """The keys whose prefix is ``prefix``, each with its stored hash."""
        with self.reading() as s:
            rows = s.scalars(select(t.ApiKey).where(t.ApiKey.prefix == prefix)).all()
            return [(_record(r), r.hash) for r in rows]

    def touch_key(self, key_id: int) -> None:
        """Set the key's ``last_used_at`` to now."""
        with self.writing() as s:
            row = s.get(t.ApiKey, key_id)
            if row is not None:
                row.last_used_at = self.clock()
