"""The topological map: rooms and their connections."""

from __future__ import annotations

from fastapi import APIRouter, Response

from service.api import convert
from service.api import schemas as s
from service.api.auth import ADMIN, READER
from service.api.deps import IdPath, StoreDep
from service.api.errors import ERRORS

router = APIRouter(prefix="/v1/map", tags=["map"], responses=ERRORS)


@router.get("", dependencies=[READER])
def get_map(store: StoreDep) -> s.MapOut:
    """Every active room and every edge (``traversals``: how often robots crossed it)."""
    rooms, edges = store.world_map()
    return s.MapOut(
        rooms=[s.MapRoom(id=r.id, name=r.name) for r in rooms],
        edges=[convert.edge(e) for e in edges],
    )


@router.post("/edges", status_code=201, dependencies=[ADMIN])
def create_edge(body: s.EdgeIn, store: StoreDep) -> s.EdgeOut:
    """Connect two rooms (stored as ``a < b``)."""
    return convert.edge(store.add_edge(body.a, body.b, body.kind))


@router.delete("/edges/{edge_id}", status_code=204, dependencies=[ADMIN])
def delete_edge(edge_id: IdPath, store: StoreDep) -> Response:
    """Remove a connection."""
    store.delete_edge(edge_id)
    return Response(status_code=204)
