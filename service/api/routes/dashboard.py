"""The admin dashboard (viewer): the building, a room, the scans and one scan, the job runs.

Each route parses its query, asks :mod:`service.dashboard` for what the page shows and
renders it (:mod:`service.api.pages`). Only ``/dashboard`` is in the OpenAPI document (the
other pages are for people, not clients).
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated
from urllib.parse import urlencode

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import HTMLResponse, RedirectResponse
from starlette.concurrency import run_in_threadpool

from service.api.auth import OPEN, VIEWER
from service.api.deps import IdPath, SettingsDep, StateDep, StoreDep
from service.api.errors import AUTH_ERRORS, UNAVAILABLE
from service.api.pages import page
from service.api.schemas import MAX_ID
from service.dashboard.building import building_view
from service.dashboard.jobs import job_runs
from service.dashboard.rooms import room_view
from service.dashboard.scans import scan_view
from service.store import ScanFilter

router = APIRouter(
    tags=["dashboard"], dependencies=[VIEWER], responses={**AUTH_ERRORS, **UNAVAILABLE}
)

OUTCOMES = ("recognized", "new_room", "ambiguous", "unrecognized", "failed", "pending")
JOBS = ("merge-duplicates", "decay")
SCANS_PER_PAGE = 50
TABLE_ROWS = 100  # rooms and edges listed under the building (all of them are drawn)
Cursor = Annotated[str | None, Query(max_length=400, description="next_cursor of a page")]
Text = Annotated[str | None, Query(max_length=200)]


# the daemon's bare address (a person's browser): to the dashboard, which asks for a key if needed
home = APIRouter(include_in_schema=False, dependencies=[OPEN])


@home.get("/")
def root() -> RedirectResponse:
    """``/`` answers 307 to ``/dashboard``."""
    return RedirectResponse("/dashboard", status_code=307)


@router.get("/dashboard", response_class=HTMLResponse)
async def dashboard(state: StateDep) -> HTMLResponse:
    """The building: every room at its place, the edges, the robots; counts and health."""
    view = await run_in_threadpool(building_view, state.store, state.settings, state.metrics)
    return page("dashboard.html", view=view, table_rows=TABLE_ROWS)


@router.get("/dashboard/rooms/{room_id}", include_in_schema=False)
def room_page(
    room_id: IdPath, store: StoreDep, settings: SettingsDep, versions_cursor: Cursor = None
) -> HTMLResponse:
    """A room: its model, its versions, the merges it absorbed, its scans."""
    return page(
        "room.html", view=room_view(store, settings, room_id, versions_cursor=versions_cursor)
    )


@router.get("/dashboard/scans/{scan_id}", include_in_schema=False)
def scan_page(scan_id: IdPath, store: StoreDep, settings: SettingsDep) -> HTMLResponse:
    """A scan over the model (or each candidate's) it matched."""
    return page("scan.html", view=scan_view(store, settings, scan_id))


def _blank(value: str | None) -> str | None:
    """A form's empty field is no filter."""
    return value.strip() or None if value is not None else None


def _room_id(text: str | None) -> int | None:
    if (text := _blank(text)) is None:
        return None
    if not text.isdigit() or not 1 <= int(text) <= MAX_ID:
        raise HTTPException(422, detail=f"room_id {text!r} is not a room id: give a whole number")
    return int(text)


def _time(name: str, text: str | None) -> datetime | None:
    """An ISO 8601 time; one without a zone is UTC."""
    if (text := _blank(text)) is None:
        return None
    try:
        at = datetime.fromisoformat(text)
    except ValueError:
        raise HTTPException(
            422, detail=f"{name} {text!r} is not a time: write it as 2026-01-05T08:00:00Z"
        ) from None
    return at if at.tzinfo is not None else at.replace(tzinfo=UTC)


def _outcome(text: str | None) -> str | None:
    if (text := _blank(text)) is not None and text not in OUTCOMES:
        raise HTTPException(422, detail=f"outcome {text!r} is not one of {', '.join(OUTCOMES)}")
    return text


@router.get("/dashboard/scans", include_in_schema=False)
def scans_page(
    store: StoreDep,
    robot_id: Text = None,
    outcome: Text = None,
    room_id: Text = None,
    since: Text = None,
    until: Text = None,
    cursor: Cursor = None,
    limit: Annotated[int, Query(ge=1, le=200, description="scans per page")] = SCANS_PER_PAGE,
) -> HTMLResponse:
    """Every scan, newest first, filtered by robot, outcome, room and time, a page at a
    time (the API's cursor)."""
    where = ScanFilter(
        robot_id=_blank(robot_id),
        outcome=_outcome(outcome),
        room_id=_room_id(room_id),
        since=_time("since", since),
        until=_time("until", until),
    )
    found = store.list_scans(where, limit=limit, cursor=_blank(cursor))
    query = {
        k: v
        for k, v in (
            ("robot_id", where.robot_id),
            ("outcome", where.outcome),
            ("room_id", where.room_id),
            ("since", _blank(since)),
            ("until", _blank(until)),
            ("limit", limit if limit != SCANS_PER_PAGE else None),
        )
        if v is not None
    }
    base = "/dashboard/scans"
    return page(
        "scans.html",
        page=found,
        filters=where,
        outcomes=OUTCOMES,
        since_text=_blank(since) or "",
        until_text=_blank(until) or "",
        cursor=_blank(cursor),
        first_href=f"{base}?{urlencode(query)}" if query else base,
        next_href=(
            f"{base}?{urlencode({**query, 'cursor': found.next_cursor})}"
            if found.next_cursor
            else None
        ),
    )


@router.get("/dashboard/jobs", include_in_schema=False)
def jobs_page(store: StoreDep, job: Text = None, cursor: Cursor = None) -> HTMLResponse:
    """The job runs, newest first, with their duration and result."""
    if (name := _blank(job)) is not None and name not in JOBS:
        raise HTTPException(422, detail=f"job {name!r} is not one of {', '.join(JOBS)}")
    runs = job_runs(store, job=name, cursor=_blank(cursor))
    query = {"job": name} if name else {}
    next_href = (
        f"/dashboard/jobs?{urlencode({**query, 'cursor': runs.next_cursor})}"
        if runs.next_cursor
        else None
    )
    return page("jobs.html", page=runs, jobs=JOBS, next_href=next_href)
