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


PAGES = ["/dashboard", "/dashboard/scans", "/dashboard/jobs", "/docs"]


@pytest.mark.parametrize("path", PAGES)
def test_the_pages_load_nothing_from_anywhere_but_the_daemon(client: TestClient, path: str) -> None:
    r = client.get(path)
    assert r.status_code == 200
    csp = r.headers["content-security-policy"]
    policy = dict(part.strip().split(" ", 1) for part in csp.split(";"))
    assert policy["default-src"] == "'none'" and policy["frame-ancestors"] == "'none'"
    assert policy["script-src"] == "'self'"  # no inline script, no other origin
    assert all("http" not in v and "*" not in v for v in policy.values()), csp
    assert "'unsafe-eval'" not in csp
    # nothing inline a strict policy would refuse, and every file is one the daemon serves
    assert "<script>" not in r.text and " style=" not in r.text and "<style" not in r.text
    for url in re.findall(r'(?:src|href)="(/static/[^"]+)"', r.text):
        assert client.get(url).status_code == 200, url
    assert not re.findall(r'(?:src|href)="https?://', r.text)


def test_only_the_dashboards_own_styles_are_allowed_and_swagger_ui_may_style_inline(
    client: TestClient,
) -> None:
    dashboard = client.get("/dashboard").headers["content-security-policy"]
    assert "style-src 'self';" in dashboard and "form-action 'self'" in dashboard
    docs = client.get("/docs")
    assert "swagger-ui" in docs.text
    assert "style-src 'self' 'unsafe-inline'" in docs.headers["content-security-policy"]
    assert client.get("/redoc").status_code == 404


def test_static_files_are_the_listed_ones_with_their_types(client: TestClient) -> None:
    css = client.get("/static/dashboard.css")
    assert css.headers["content-type"].startswith("text/css")
    assert css.headers["x-content-type-options"] == "nosniff"
    js = client.get("/static/swagger-ui-bundle.js")
    assert js.headers["content-type"].startswith("text/javascript") and len(js.content) > 10**5
    again = client.get("/static/dashboard.css", headers={"If-None-Match": css.headers["etag"]})
    assert again.status_code == 304
    missing = client.get("/static/pages.py")
    assert missing.status_code == 404 and "dashboard.css" in missing.json()["detail"]
    assert client.get("/static/..%2Fpages.py").status_code == 404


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
