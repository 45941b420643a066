"""``roomrec keys`` and protected mode: ``roomrec serve`` off loopback needs a credential."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from service.cli import main
from tests.support import make_client


def _create(capsys: pytest.CaptureFixture[str], db: Path, role: str, name: str) -> str:
    assert main(["keys", "create", "--db", str(db), "--role", role, "--name", name]) == 0
    out = capsys.readouterr()
    key = out.out.splitlines()[-1]
    assert key.startswith("rr_") and key == out.out.strip()  # alone on its line
    assert name in out.err and role in out.err
    return key


def test_keys_create_list_and_revoke(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "k.db"
    robot = _create(capsys, db, "robot", "robot-7")
    viewer = _create(capsys, db, "viewer", "wall-screen")
    assert main(["keys", "list", "--db", str(db)]) == 0
    listing = capsys.readouterr().out
    header, *rows = listing.splitlines()
    assert header.split() == ["name", "role", "prefix", "created", "last", "used", "revoked"]
    assert [r.split()[:3] for r in rows] == [
        ["robot-7", "robot", robot[:11]],
        ["wall-screen", "viewer", viewer[:11]],
    ]
    assert robot not in listing and viewer not in listing
    with make_client(tmp_path, db_url=f"sqlite:///{db}", key_recheck_s=0) as c:
        auth = {"Authorization": f"Bearer {robot}"}
        assert c.get("/v1/map", headers=auth).status_code == 200
        assert main(["keys", "revoke", "--db", str(db), "robot-7"]) == 0
        assert "revoked key 'robot-7'" in capsys.readouterr().out
        assert c.get("/v1/map", headers=auth).status_code == 401
    assert main(["keys", "list", "--db", str(db)]) == 0
    revoked_row = capsys.readouterr().out.splitlines()[1].split()
    assert revoked_row[-1] != "-" and revoked_row[-2] != "-"  # revoked, and it was used


def test_keys_refuse_a_taken_name_an_unknown_role_and_an_unknown_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url = f"sqlite:///{tmp_path / 'k.db'}"
    assert main(["keys", "create", "--db-url", url, "--role", "admin", "--name", "ops"]) == 0
    assert main(["keys", "create", "--db-url", url, "--role", "admin", "--name", "ops"]) == 1
    assert "exists" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["keys", "create", "--db-url", url, "--role", "root", "--name", "x"])
    assert main(["keys", "revoke", "--db-url", url, "nobody"]) == 1
    assert "keys list" in capsys.readouterr().err


@pytest.fixture
def served(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    """The servers `roomrec serve` starts (which do not run): ``{host, port}`` each."""
    import uvicorn

    calls: list[dict[str, Any]] = []

    def run(server: uvicorn.Server, sockets: object = None) -> None:
        calls.append({"host": server.config.host, "port": server.config.port})

    monkeypatch.setattr(uvicorn.Server, "run", run)
    for name in list(os.environ):
        if name.startswith("ROOMREC_") and name != "ROOMREC_TEST_PG_URL":
            monkeypatch.delenv(name)
    return calls


def _serve(db: Path, host: str, *extra: str) -> int:
    return main(["serve", "--db", str(db), "--host", host, "--port", "8099", *extra])


def test_serve_refuses_a_public_address_with_no_key(
    tmp_path: Path, served: list[dict[str, Any]], capsys: pytest.CaptureFixture[str]
) -> None:
    assert _serve(tmp_path / "r.db", "0.0.0.0") == 2
    assert served == []
    err = capsys.readouterr().err
    assert "refusing to serve on 0.0.0.0" in err and "roomrec keys create" in err


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "::1"])
def test_serve_on_loopback_needs_no_key(
    tmp_path: Path, served: list[dict[str, Any]], host: str
) -> None:
    assert _serve(tmp_path / "r.db", host) == 0
    assert served[0]["host"] == host


def test_serve_insecure_serves_anyway_with_a_warning(
    tmp_path: Path, served: list[dict[str, Any]], caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.WARNING, logger="roomrec"):
        assert _serve(tmp_path / "r.db", "0.0.0.0", "--insecure") == 0
    assert served[0]["host"] == "0.0.0.0"
    assert any("--insecure" in r.getMessage() for r in caplog.records)


def test_serve_on_a_public_address_with_a_key_or_the_admin_token(
    tmp_path: Path,
    served: list[dict[str, Any]],
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    _create(capsys, tmp_path / "k.db", "viewer", "v")
    assert _serve(tmp_path / "k.db", "0.0.0.0") == 0
    monkeypatch.setenv("ROOMREC_ADMIN_TOKEN", "tok")
    assert _serve(tmp_path / "t.db", "0.0.0.0") == 0
    assert len(served) == 2


def test_the_real_command_exits_at_once(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROOMREC_")}
    cmd = [sys.executable, "-m", "service.cli", "serve", "--db", str(tmp_path / "x.db")]
    done = subprocess.run(
        [*cmd, "--host", "0.0.0.0"], env=env, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 2 and "roomrec keys create" in done.stderr
