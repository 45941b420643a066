"""Scans: upload (JSON or stereo images), and read back what was stored."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Query, Request, Response
from pydantic import AwareDatetime, ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile

from roomrec_core import Pose2
from service.api import convert
from service.api import listings as ls
from service.api import schemas as s
from service.api.auth import READER, ROBOT
from service.api.deps import Cursor, IdPath, Limit, PipelineDep, SettingsDep, StoreDep
from service.api.errors import ERRORS, validation_detail
from service.api.inputs import (
    ScanLimits,
    check_odometry,
    check_taken_at,
    parse_features,
    parse_stereo,
    time_range,
)
from service.api.inputs import scan_limits as limits
from service.api.schemas import DbId
from service.domain import ABSENT, LOST, FeatureKind, Hint
from service.pipeline import Pipeline, ScanInput, ScanResult
from service.settings import Settings
from service.store import Invalid, ScanFilter

OutcomeFilter = Literal["recognized", "new_room", "ambiguous", "unrecognized", "failed", "pending"]

router = APIRouter(prefix="/v1/scans", tags=["scans"], responses=ERRORS)

STEREO_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["meta"],
                    "properties": {
                        "meta": {
                            "type": "string",
                            "contentMediaType": "application/json",
                            "contentSchema": {"$ref": "#/components/schemas/StereoMeta"},
                            "description": "JSON: robot_id, taken_at, mode, hint, camera, views "
                            "(schema StereoMeta)",
                        }
                    },
                    "additionalProperties": {
                        "type": "string",
                        "format": "binary",
                        "description": "an image part (PNG or JPEG) named by views[].left/right",
                    },
                }
            }
        },
    }
}


def hint_of(meta: s.ScanMeta) -> Hint:
    """The hint as uploaded: absent (the field not sent), ``null`` (lost) or a room."""
    if "hint" not in meta.model_fields_set:
        return ABSENT
    return LOST if meta.hint is None else Hint.room(meta.hint.room_id)


def scan_input(
    meta: s.ScanMeta,
    *,
    now: datetime,
    limits: ScanLimits,
    feature_kind: FeatureKind,
    features: np.ndarray,
    images: tuple[tuple[str, bytes], ...] = (),
) -> ScanInput:
    """The pipeline's input: the meta checked (taken_at near the clock, odometry bounded)."""
    if meta.odometry is not None:
        check_odometry(meta.odometry.x, meta.odometry.y, limits=limits)
    taken_at = now
    if meta.taken_at is not None:
        taken_at = check_taken_at(meta.taken_at, now=now, limits=limits)
    return ScanInput(
        robot_id=meta.robot_id,
        taken_at=taken_at,
        clock_from_robot=meta.taken_at is not None,
        mode=meta.mode,
        hint=hint_of(meta),
        feature_kind=feature_kind,
        features=features,
        images=images,
        odometry=(
            None
            if meta.odometry is None
            else Pose2(meta.odometry.x, meta.odometry.y, meta.odometry.theta)
        ),
    )


def answer(result: ScanResult, response: Response) -> s.ScanOut:
    response.status_code = 200 if result.scan_id is None else 201
    return s.ScanOut(
        scan_id=result.scan_id,
        outcome=result.outcome,
        room_id=result.room_id,
        pose=convert.pose(result.pose),
        match=convert.match(result.match),
        candidates=[convert.candidate(c) for c in result.candidates],
        searched=result.searched,
        annotations=[convert.annotation(a) for a in result.annotations],
        discriminating=result.discriminating.tolist(),
        pending=result.pending,
        founded_room_id=result.founded_room_id,
    )


@router.post(
    "",
    status_code=201,
    dependencies=[ROBOT],
    responses={200: {"model": s.ScanOut, "description": "mode query: nothing stored"}},
)
async def create_scan(
    body: s.ScanIn, response: Response, pipeline: PipelineDep, settings: SettingsDep
) -> s.ScanOut:
    """Upload a scan of groundplane points or 3-D segments (see the modes in docs/api.md)."""
    # async, with one hop to a worker thread for all the blocking work (the response check
    # of a sync endpoint would be a second)
    result = await run_in_threadpool(_scan, pipeline, settings, body)
    return answer(result, response)


def _scan(pipeline: Pipeline, settings: Settings, body: s.ScanIn) -> ScanResult:
    kind, features = parse_features(body.points, body.segments, limits=limits(settings))
    scan = scan_input(
        body,
        now=pipeline.store.clock(),
        limits=limits(settings),
        feature_kind=kind,
        features=features,
    )
    return pipeline.handle(scan)


@router.post(
    "/stereo",
    status_code=201,
    dependencies=[ROBOT],
    responses={200: {"model": s.ScanOut, "description": "mode query: nothing stored"}},
    openapi_extra=STEREO_BODY,
)
async def create_stereo_scan(
    request: Request, response: Response, pipeline: PipelineDep, settings: SettingsDep
) -> s.ScanOut:
    """Upload a stereo scan: a ``meta`` JSON part and the views' left and right images."""
    try:
        form = await request.form(
            max_files=2 * settings.max_stereo_views, max_fields=4, max_part_size=1 << 20
        )
    except Exception as exc:  # malformed multipart, too many parts
        raise Invalid(f"the body is not a usable multipart/form-data upload: {exc}") from exc
    try:
        raw_meta = form.get("meta")
        if raw_meta is None:
            raise Invalid("part 'meta' is missing; send the scan's fields as JSON in part 'meta'")
        meta_text = await _text(raw_meta)
        try:
            meta = s.StereoMeta.model_validate_json(meta_text)
        except ValidationError as exc:
            raise Invalid("meta: " + validation_detail(exc.errors())) from exc  # type: ignore[arg-type]
        parts: dict[str, bytes] = {}
        for name, value in form.multi_items():
            if name != "meta" and isinstance(value, UploadFile):
                parts[name] = await value.read()
    finally:
        await form.close()
    result = await run_in_threadpool(_stereo, pipeline, settings, meta, parts)
    return answer(result, response)


async def _text(part: UploadFile | str) -> str:
    """The ``meta`` part as text (UTF-8, as JSON is)."""
    if not isinstance(part, UploadFile):
        return part
    try:
        return (await part.read()).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise Invalid(f"part 'meta' is not UTF-8 text ({exc.reason} at byte {exc.start})") from exc


def _stereo(
    pipeline: Pipeline,
    settings: Settings,
    meta: s.StereoMeta,
    parts: dict[str, bytes],
) -> ScanResult:
    views, camera = parse_stereo(meta.views, meta.camera, parts, limits=limits(settings))
    try:
        segments = pipeline.workers.extract_segments(
            views, camera, max_edges=settings.max_stereo_edges
        )
    except ValueError as exc:
        raise Invalid(f"the stereo views cannot be used: {exc}") from exc
    kind, features = parse_features(None, np.asarray(segments).tolist(), limits=limits(settings))
    images: tuple[tuple[str, bytes], ...] = ()
    if settings.keep_stereo_images:
        images = tuple(sorted(parts.items()))
    scan = scan_input(
        meta,
        now=pipeline.store.clock(),
        limits=limits(settings),
        feature_kind=kind,
        features=features,
        images=images,
    )
    return pipeline.handle(scan)


@router.get("", dependencies=[READER])
def list_scans(
    store: StoreDep,
    robot_id: Annotated[str | None, Query(min_length=1, max_length=200)] = None,
    outcome: Annotated[OutcomeFilter | None, Query(description="pending: not processed")] = None,
    room_id: Annotated[DbId | None, Query(description="Scans placed in this room.")] = None,
    since: Annotated[AwareDatetime | None, Query(description="taken_at >= since")] = None,
    until: Annotated[AwareDatetime | None, Query(description="taken_at < until")] = None,
    limit: Limit = 50,
    cursor: Cursor = None,
) -> ls.ScanPage:
    """The stored scans, newest first, filtered, a page at a time (their outcome, not their
    features: GET /v1/scans/{scan_id} has those)."""
    where = ScanFilter(robot_id, outcome, room_id, *time_range(since, until))
    page = store.list_scans(where, limit, cursor)
    return ls.ScanPage(
        data=[convert.scan_summary(r) for r in page.items],
        count=page.count,
        next_cursor=page.next_cursor,
    )


@router.get("/{scan_id}", dependencies=[READER])
def get_scan(scan_id: IdPath, store: StoreDep) -> s.ScanDetail:
    """A stored scan: its features as uploaded, its outcome and its decision's candidates."""
    return convert.scan_detail(store.get_scan(scan_id))
