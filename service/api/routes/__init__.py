"""One router per resource; each is thin: parse, call the core or the store, shape the answer."""

from fastapi import APIRouter

from service.api.routes import (
    admin,
    dashboard,
    docs,
    map,
    robots,
    rooms,
    scans,
    static,
    system,
)

ROUTERS: tuple[APIRouter, ...] = (
    scans.router,
    rooms.router,
    map.router,
    robots.router,
    admin.router,
    system.router,
    dashboard.router,
    dashboard.home,
    docs.router,
    static.router,
)

__all__ = ["ROUTERS"]
