"""The dashboard in a real headless Chromium (Debian's ``chromium`` and ``chromium-driver``,
driven by selenium) against a real ``roomrec serve`` on loopback, filled by ``roomrec demo``.

The browser is cut off from everything but loopback: its host resolver maps every name to
nothing but 127.0.0.1, and its proxy is a dead port (loopback bypasses it); every request it
made is read back from its performance log and must have gone to 127.0.0.1.

Screenshots go to ``artifacts/screenshots/`` (not committed). ``ROOMREC_TEST_REFRESH_SCREENSHOTS=1``
also writes the README's two pictures, ``docs/img/dashboard-building.png`` and
``docs/img/dashboard-scan.png``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import httpx
import pytest

from roomrec_core.datasets.carmen import load_station_views
from roomrec_eval.demo import DEFAULT_LOG
from roomrec_eval.launch import Daemon, daemon_process, free_port

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
ARTIFACTS = REPO / "artifacts" / "screenshots"
README_IMAGES = REPO / "docs" / "img"
REFRESH = os.environ.get("ROOMREC_TEST_REFRESH_SCREENSHOTS") == "1"
LOOPBACK = {"127.0.0.1"}

if not (CHROMIUM.is_file() and CHROMEDRIVER.is_file()):
    pytest.skip(
        f"no {CHROMIUM} and {CHROMEDRIVER}: apt-get install -y chromium chromium-driver "
        "(.ci/run does) to run the browser tests",
        allow_module_level=True,
    )
webdriver = pytest.importorskip("selenium.webdriver", reason="selenium (the dev extra)")
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support import expected_conditions as ec  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402


@pytest.fixture(scope="module")
def demo_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A database filled by ``roomrec demo`` (its own daemon, then stopped)."""
    work = tmp_path_factory.mktemp("demo")
    db = work / "demo.db"
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROOMREC_")}
    done = subprocess.run(
        [sys.executable, "-m", "service.cli", "demo", "--db", str(db)],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )
    (work / "demo.out").write_text(done.stdout + done.stderr)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return db


@pytest.fixture(scope="module")
def daemon(demo_db: Path) -> Iterator[Daemon]:
    with daemon_process(
        db_path=demo_db,
        log_path=demo_db.parent / "serve.log",
        settings_env={"ROOMREC_MERGE_INTERVAL_S": "0", "ROOMREC_DECAY_INTERVAL_S": "0"},
        startup_timeout_s=300.0,
    ) as d:
        yield d


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """Headless Chromium that can reach loopback only; selenium is given the browser and the
    driver, so that selenium-manager has nothing to look up or download."""
    os.environ["SE_OFFLINE"] = "true"  # selenium-manager, were it asked, stays offline
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    dead_proxy = f"127.0.0.1:{free_port()}"  # nothing listens there
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--window-size=1400,1000",
        "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
        f"--proxy-server=http://{dead_proxy}",
        "--proxy-bypass-list=127.0.0.1",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-default-apps",
        "--disable-extensions",
        "--disable-sync",
    ):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"performance": "ALL", "browser": "ALL"})
    service = webdriver.ChromeService(executable_path=str(CHROMEDRIVER))
    driver = webdriver.Chrome(options=options, service=service)
    driver.set_page_load_timeout(120)
    try:
        yield driver
    finally:
        driver.quit()


def requested_urls(driver: Any) -> list[str]:
    """Every URL the browser asked for since the last call (its performance log)."""
    urls = []
    for entry in driver.get_log("performance"):
        message = json.loads(entry["message"])["message"]
        if message["method"] == "Network.requestWillBeSent":
            urls.append(message["params"]["request"]["url"])
    return urls


def assert_only_loopback(driver: Any) -> list[str]:
    urls = requested_urls(driver)
    away = [
        u
        for u in urls
        if urlsplit(u).scheme in ("http", "https", "ws", "wss")
        and urlsplit(u).hostname not in LOOPBACK
    ]
    assert away == [], f"requests left loopback: {away}"
    return urls


def assert_no_page_errors(driver: Any) -> None:
    """No script error and no refusal by the Content-Security-Policy in the console."""
    severe = [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    assert severe == [], severe


def screenshot(driver: Any, name: str, readme_name: str | None = None) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    assert driver.save_screenshot(str(path)), path
    if REFRESH and readme_name is not None:
        README_IMAGES.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, README_IMAGES / readme_name)
    return path


def wait_for(driver: Any, css: str, timeout_s: float = 60.0) -> Any:
    return WebDriverWait(driver, timeout_s).until(
        ec.presence_of_element_located((By.CSS_SELECTOR, css))
    )


def test_the_building_page_shows_every_room_and_robot(browser: Any, daemon: Daemon) -> None:
    rooms = {str(r["id"]) for r in httpx.get(f"{daemon.base_url}/v1/map").json()["rooms"]}
    robots = {r["robot_id"] for r in httpx.get(f"{daemon.base_url}/v1/robots").json()["data"]}
    assert len(rooms) >= 5 and robots == {"sim-robot", "intel-robot"}
    browser.get(f"{daemon.base_url}/dashboard")
    wait_for(browser, "svg.building")
    drawn = {
        g.get_attribute("data-room")
        for g in browser.find_elements(By.CSS_SELECTOR, "svg.building g.room")
    }
    assert drawn == rooms
    spots = browser.find_elements(By.CSS_SELECTOR, "svg.building g.robot-spot")
    assert {s.get_attribute("data-robot") for s in spots} == robots
    assert all(s.is_displayed() for s in spots)
    listed = browser.find_elements(By.CSS_SELECTOR, "table#robots tr[data-robot]")
    assert {r.get_attribute("data-robot") for r in listed} == robots
    # the zoom buttons (dashboard.js) change what the picture shows
    svg = browser.find_element(By.CSS_SELECTOR, "svg.building")
    before = svg.get_dom_attribute("viewBox")
    browser.find_element(By.CSS_SELECTOR, ".zoom-buttons button[title='zoom in']").click()
    assert svg.get_dom_attribute("viewBox") != before
    browser.find_element(By.CSS_SELECTOR, ".zoom-buttons button[title='show all']").click()
    assert svg.get_dom_attribute("viewBox") == before
    screenshot(browser, "building", "dashboard-building.png")
    urls = assert_only_loopback(browser)
    assert any(u.endswith("/static/dashboard.js") for u in urls)
    assert_no_page_errors(browser)


def test_clicking_a_scan_opens_its_overlay(browser: Any, daemon: Daemon) -> None:
    browser.get(f"{daemon.base_url}/dashboard/scans?outcome=recognized")
    link = wait_for(browser, "table#scans a.scan-link")
    scan_id = link.text
    link.click()
    WebDriverWait(browser, 60).until(ec.url_contains(f"/dashboard/scans/{scan_id}"))
    overlay = wait_for(browser, "svg.overlay")
    matched = overlay.find_elements(By.CSS_SELECTOR, "circle.matched")
    unmatched = overlay.find_elements(By.CSS_SELECTOR, "circle.unmatched")
    scan = httpx.get(f"{daemon.base_url}/v1/scans/{scan_id}").json()
    assert len(matched) + len(unmatched) == scan["match"]["data_points"]
    share = browser.find_element(By.ID, "matched-share").text
    assert share.startswith(f"{100 * scan['match']['matched_fraction']:.1f} %")
    screenshot(browser, "scan-overlay", "dashboard-scan.png")
    assert_only_loopback(browser)
    assert_no_page_errors(browser)


def _a_lost_scan_of_few_points(daemon: Daemon) -> None:
    """The demo's lost robot sends one more scan: every fourth point of a view it explored,
    which several places fit (its whole views are all recognized since tracking pins its
    motion along corridors, so the demo leaves no ambiguous answer of its own)."""
    views = load_station_views(DEFAULT_LOG)
    points = views[20].points_xy[::4]
    body = {"robot_id": "intel-robot", "points": points.tolist(), "hint": None}
    answer = httpx.post(f"{daemon.base_url}/v1/scans", json=body, timeout=60.0).json()
    assert answer["outcome"] == "ambiguous", answer


def test_an_ambiguous_scan_shows_its_candidates(browser: Any, daemon: Daemon) -> None:
    _a_lost_scan_of_few_points(daemon)
    browser.get(f"{daemon.base_url}/dashboard/scans?outcome=ambiguous")
    wait_for(browser, "table#scans a.scan-link")
    links = browser.find_elements(By.CSS_SELECTOR, "table#scans a.scan-link")
    scans = {a.text: httpx.get(f"{daemon.base_url}/v1/scans/{a.text}").json() for a in links}
    assert all(sc["outcome"] == "ambiguous" for sc in scans.values())
    # the lost robot's ambiguous answer had two places or more that fit (a tracked robot's
    # may name one: its motion left nothing, it dead-reckons)
    rivals = [sid for sid, sc in scans.items() if len(sc["candidates"]) >= 2]
    assert rivals, {sid: len(sc["candidates"]) for sid, sc in scans.items()}
    scan = scans[rivals[0]]
    browser.find_element(By.LINK_TEXT, rivals[0]).click()
    wait_for(browser, "table#candidates")
    figures = browser.find_elements(By.CSS_SELECTOR, "figure.overlay-figure")
    assert [f.get_attribute("data-room") for f in figures] == [
        str(c["room_id"]) for c in scan["candidates"]
    ]
    places = browser.find_elements(By.CSS_SELECTOR, "svg.overlay path.discriminating")
    assert len(places) == len(figures) * len(scan["discriminating"]) > 0
    screenshot(browser, "ambiguous-scan")
    assert_only_loopback(browser)
    assert_no_page_errors(browser)


def test_a_merged_rooms_page_shows_the_merge(browser: Any, daemon: Daemon) -> None:
    merges = httpx.get(f"{daemon.base_url}/v1/admin/merges").json()["data"]
    assert merges, "the demo's duplicate-merge job merged rooms of the real log"
    merge = merges[0]
    browser.get(f"{daemon.base_url}/dashboard/rooms/{merge['survivor']}")
    table = wait_for(browser, "table#merges")
    assert f"room {merge['absorbed']}" in table.text
    t = merge["transform"]
    assert re.search(rf"{t['x']:.2f} m, {t['y']:.2f} m", table.text), table.text
    screenshot(browser, "merged-room")
    table.find_element(By.LINK_TEXT, f"room {merge['absorbed']}").click()
    note = wait_for(browser, "#absorbed-by")
    assert f"room {merge['survivor']}" in note.text
    assert_only_loopback(browser)
    assert_no_page_errors(browser)


def test_the_api_docs_render_their_operations_with_the_network_cut_off(
    browser: Any, daemon: Daemon
) -> None:
    doc = httpx.get(f"{daemon.base_url}/openapi.json").json()
    operations = sum(len(ops) for ops in doc["paths"].values())
    browser.get(f"{daemon.base_url}/docs")
    WebDriverWait(browser, 90).until(
        lambda d: len(d.find_elements(By.CSS_SELECTOR, ".opblock")) >= operations
    )
    shown = browser.find_elements(By.CSS_SELECTOR, ".opblock .opblock-summary-path")
    paths = {e.get_attribute("data-path") or e.text for e in shown}
    assert "/v1/scans" in {p.replace("\u200b", "") for p in paths}
    screenshot(browser, "api-docs")
    urls = assert_only_loopback(browser)
    assert any(u.endswith("/static/swagger-ui-bundle.js") for u in urls)
    assert_no_page_errors(browser)
