"""The admin dashboard: one HTML page of rooms, the map and recent scans."""

from __future__ import annotations

import base64
import hashlib
from html import escape

from fastapi import APIRouter
from fastapi.responses import HTMLResponse

from service.api.auth import VIEWER
from service.api.deps import StoreDep
from service.api.errors import AUTH_ERRORS, UNAVAILABLE

router = APIRouter(
    tags=["dashboard"], dependencies=[VIEWER], responses={**AUTH_ERRORS, **UNAVAILABLE}
)

STYLE = """
body { font-family: sans-serif; margin: 2em; color: #222 }
table { border-collapse: collapse; margin-bottom: 2em }
td, th { border: 1px solid #ccc; padding: 4px 8px; text-align: left }
.rooms { display: flex; flex-wrap: wrap; gap: 1em }
.room { border: 1px solid #ccc; padding: 0.5em }
.room img { max-width: 260px; max-height: 260px; display: block }
"""
# Nothing but this page's own style and pictures from this daemon.
CSP = (
    "default-src 'none'; img-src 'self'; "
    f"style-src 'sha256-{base64.b64encode(hashlib.sha256(STYLE.encode()).digest()).decode()}'; "
    "base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
)


@router.get("/dashboard", response_class=HTMLResponse)
def dashboard(store: StoreDep) -> HTMLResponse:
    """Rooms with their model pictures, the map's edges and the latest scans."""
    stats = store.stats()
    rooms, edges = store.world_map()
    scans = store.recent_scans(limit=25)
    cards = "".join(
        f'<div class="room"><b>room {r.id}</b> {escape(r.name or "")}<br>'
        f"{r.n_points} points, version {r.version}"
        f'<a href="/v1/rooms/{r.id}"><img src="/v1/rooms/{r.id}/image.svg" '
        f'alt="model of room {r.id}"></a></div>'
        for r in rooms
    )
    edge_rows = "".join(
        f"<tr><td>{e.id}</td><td>{e.a}</td><td>{e.b}</td><td>{escape(e.kind)}</td>"
        f"<td>{e.traversals}</td></tr>"
        for e in edges
    )
    scan_rows = "".join(
        f'<tr><td><a href="/v1/scans/{sc.id}">{sc.id}</a></td><td>{escape(sc.robot_id)}</td>'
        f"<td>{sc.taken_at.isoformat()}</td><td>{sc.mode}</td>"
        f"<td>{escape(sc.outcome or 'pending')}</td><td>{sc.room_id or ''}</td>"
        f"<td>{len(sc.features)}</td></tr>"
        for sc in scans
    )
    page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>roomrec</title><style>{STYLE}</style></head>
<body>
<h1>roomrec</h1>
<p>{stats["rooms"]} rooms ({stats["rooms_merged"]} merged away), {stats["model_points"]} model
points, {stats["scans"]} scans, {stats["robots"]} robots, {stats["merges"]} merges.
<a href="/metrics">metrics</a> · <a href="/docs">API</a></p>
<h2>Rooms</h2><div class="rooms">{cards or "<p>no rooms yet</p>"}</div>
<h2>Map</h2>
<table><tr><th>edge</th><th>a</th><th>b</th><th>kind</th><th>traversals</th></tr>{edge_rows}</table>
<h2>Recent scans</h2>
<table><tr><th>scan</th><th>robot</th><th>taken at</th><th>mode</th><th>outcome</th>
<th>room</th><th>features</th></tr>{scan_rows}</table>
</body></html>"""
    return HTMLResponse(page, headers={"Content-Security-Policy": CSP})
