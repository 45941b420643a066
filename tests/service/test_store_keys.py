"""The API-key aggregate of the store: created hashed, listed, revoked, found by prefix."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from service.store import Conflict, Invalid, NotFound, Store, prefix_of, secret_matches, tables
from tests.support import FakeClock


def test_a_new_key_is_random_and_only_its_hash_and_prefix_are_stored(store: Store) -> None:
    assert not store.has_keys()
    record, secret = store.create_key("robot-7", "robot")
    other, other_secret = store.create_key("ops", "admin")
    assert secret.startswith("rr_") and len(secret) >= 43 and secret != other_secret
    assert (record.name, record.role, record.prefix) == ("robot-7", "robot", prefix_of(secret))
    assert record.last_used_at is None and record.revoked_at is None
    with store.reading() as s:
        rows = s.scalars(select(tables.ApiKey)).all()
        stored = " ".join(f"{r.name} {r.prefix} {r.hash}" for r in rows)
    assert secret not in stored and secret[len(record.prefix) :] not in stored
    assert store.has_keys()
    [(found, stored_hash)] = store.keys_with_prefix(record.prefix)
    assert found == record and secret_matches(secret, stored_hash)
    assert not secret_matches(other_secret, stored_hash)
    assert not secret_matches(secret, "scrypt$garbage")


def test_names_are_unique_and_roles_known(store: Store) -> None:
    store.create_key("a", "viewer")
    with pytest.raises(Conflict, match="exists"):
        store.create_key("a", "admin")
    with pytest.raises(Invalid, match="robot, viewer, admin"):
        store.create_key("b", "root")


def test_revoked_keys_stay_listed_and_count_as_keys(store: Store, clock: FakeClock) -> None:
    store.create_key("a", "viewer")
    clock.advance(60)
    revoked = store.revoke_key("a")
    assert revoked.revoked_at == clock.now
    clock.advance(60)
    assert store.revoke_key("a").revoked_at == revoked.revoked_at  # the first time is kept
    assert [k.name for k in store.list_keys()] == ["a"] and store.has_keys()
    with pytest.raises(NotFound, match="keys list"):
        store.revoke_key("nobody")


def test_touch_records_the_last_use(store: Store, clock: FakeClock) -> None:
    record, _ = store.create_key("a", "robot")
    clock.advance(5)
    store.touch_key(record.id)
    assert store.list_keys()[0].last_used_at == clock.now
