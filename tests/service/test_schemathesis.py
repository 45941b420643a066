"""A bounded schemathesis run over the in-process app (no network): no 5xx, and every answer
fits the OpenAPI document (status codes, content types, bodies, headers)."""

from __future__ import annotations

import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, Phase, settings
from schemathesis.checks import (
    content_type_conformance,
    not_a_server_error,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from service.api.app import create_app
from service.settings import Settings
from tests.support import body, room_points, sqlite_url

CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
]


# The app is built here (nothing connects before its lifespan) so that schemathesis reads its
# document at collection; the fixture below runs the lifespan on a database in a temp dir.
TMP = Path(tempfile.mkdtemp(prefix="roomrec-schemathesis-"))
APP = create_app(Settings(db_url=sqlite_url(TMP), merge_interval_s=0, decay_interval_s=0))
# A loopback daemon answers loopback Host names only (DNS rebinding), not schemathesis's
# default "testserver"; the app is open (no key, no admin token), so no credential is needed.
BASE_URL = "http://localhost"
schema = schemathesis.openapi.from_asgi("/openapi.json", APP, headers={"Host": "localhost"})
# /readyz answers 503 by design while any start-up step runs (tests/service/test_health.py
# checks when); schemathesis counts every 5xx as a failure, so it is left out here.
schema = schema.exclude(path="/readyz")


@pytest.fixture(scope="module", autouse=True)
def seeded() -> Iterator[TestClient]:
    """The app up, with two rooms, an edge and an annotation (ids 1 exist)."""
    with TestClient(APP, base_url=BASE_URL, raise_server_exceptions=False) as client:
        # the claim is about a ready daemon: before /readyz says so, 503 is the right answer
        deadline = time.monotonic() + 120.0
        while client.get("/readyz").status_code != 200:
            assert time.monotonic() < deadline, client.get("/readyz").json()
            time.sleep(0.1)
        rng = np.random.default_rng(0)
        for _ in range(2):
            client.post("/v1/scans", json=body(room_points(rng), mode="new_room"))
        client.post("/v1/map/edges", json={"a": 1, "b": 2})
        client.post("/v1/rooms/1/annotations", json={"kind": "door", "x": 1.0, "y": 1.0})
        yield client
    shutil.rmtree(TMP, ignore_errors=True)


@schema.parametrize()
@settings(
    max_examples=5,
    phases=[Phase.explicit, Phase.generate],
    deadline=None,
    suppress_health_check=list(HealthCheck),
    derandomize=True,
)
def test_no_server_error_and_every_answer_fits_the_schema(case: Any) -> None:
    case.call_and_validate(base_url=BASE_URL, checks=CHECKS)
