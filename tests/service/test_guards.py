"""The Host check on loopback, the security headers, and keys kept out of the access log."""

from __future__ import annotations

import base64
import hashlib
import logging
import re
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from service.api.guards import host_name
from service.logs import RedactKeys
from tests.support import make_client


@pytest.mark.parametrize(
    ("header", "name"),
    [
        ("localhost:8080", "localhost"),
        ("[::1]:8080", "::1"),
        ("127.0.0.1", "127.0.0.1"),
        ("Example.COM", "example.com"),
        ("[::1]", "::1"),
        ("", ""),
    ],
)
def test_host_name_drops_the_port(header: str, name: str) -> None:
    assert host_name(header) == name


@pytest.mark.parametrize("host", ["localhost", "localhost:8080", "127.0.0.1:9", "[::1]:8080"])
def test_a_loopback_daemon_answers_loopback_names(client: TestClient, host: str) -> None:
    assert client.get("/healthz", headers={"Host": host}).status_code == 200


@pytest.mark.parametrize(
    "host", ["evil.example", "evil.example:8080", "127.0.0.1.nip.io", "10.0.0.5"]
)
def test_a_loopback_daemon_refuses_other_hosts(client: TestClient, host: str) -> None:
    r = client.get("/v1/rooms", headers={"Host": host})
    assert r.status_code == 400 and "ROOMREC_ALLOWED_HOSTS" in r.json()["detail"]
    assert r.headers["x-content-type-options"] == "nosniff"


def test_allowed_hosts_adds_names_and_other_addresses_check_none(tmp_path: Path) -> None:
    with make_client(tmp_path / "a", allowed_hosts="roomrec.lab, proxy.lab") as c:
        assert c.get("/healthz", headers={"Host": "proxy.lab:443"}).status_code == 200
        assert c.get("/healthz", headers={"Host": "other.lab"}).status_code == 400
    with make_client(tmp_path / "b", host="0.0.0.0") as c:
        assert c.get("/healthz", headers={"Host": "roomrec.lab"}).status_code == 200


def test_every_answer_says_nosniff(client: TestClient) -> None:
    for path in ("/healthz", "/v1/rooms", "/v1/rooms/99", "/metrics", "/v1/rooms/x"):
        r = client.get(path)
        assert r.headers["x-content-type-options"] == "nosniff", path
        assert r.headers["referrer-policy"] == "no-referrer"
    assert "content-security-policy" not in client.get("/v1/rooms").headers


def _sha256(text: str) -> str:
    return "'sha256-" + base64.b64encode(hashlib.sha256(text.encode()).digest()).decode() + "'"


def test_the_dashboard_allows_only_its_own_style_and_pictures(client: TestClient) -> None:
    r = client.get("/dashboard")
    csp = r.headers["content-security-policy"]
    style = re.search(r"<style>(.*?)</style>", r.text, flags=re.S)
    assert style is not None
    assert f"style-src {_sha256(style.group(1))}" in csp
    assert "default-src 'none'" in csp and "img-src 'self'" in csp
    assert "frame-ancestors 'none'" in csp and "script-src" not in csp


def test_the_docs_allow_swagger_ui_from_its_cdn_and_its_inline_script(client: TestClient) -> None:
    r = client.get("/docs")
    assert r.status_code == 200 and "swagger-ui" in r.text
    csp = r.headers["content-security-policy"]
    inline = re.findall(r"<script>(.*?)</script>", r.text, flags=re.S)
    assert len(inline) == 1
    assert "script-src https://cdn.jsdelivr.net " + _sha256(inline[0]) in csp
    assert "connect-src 'self'" in csp and "'unsafe-eval'" not in csp
    assert client.get("/redoc").status_code == 404


def test_keys_in_the_access_log_are_redacted() -> None:
    record = logging.LogRecord(
        "uvicorn.access",
        logging.INFO,
        "",
        0,
        '%s - "%s %s HTTP/%s" %d',
        ("127.0.0.1:5", "GET", "/dashboard?x=1&key=rr_secret&y=2", "1.1", 303),
        None,
    )
    assert RedactKeys().filter(record)
    assert "rr_secret" not in record.getMessage() and "key=***&y=2" in record.getMessage()
