"""POST /v1/scans/stereo: multipart uploads of rectified pairs, validated before storing."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient

from tests.support import app_engine, dump, make_client

CAMERA = {"fx": 200.0, "fy": 200.0, "cx": 160.0, "cy": 120.0, "baseline_m": 0.15, "height_m": 1.2}


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return bytes(buf)


def _upload(meta: dict[str, Any], images: dict[str, bytes]) -> dict[str, Any]:
    files: list[tuple[str, tuple[str, bytes, str]]] = [
        (name, (f"{name}.png", data, "image/png")) for name, data in images.items()
    ]
    return {"data": {"meta": json.dumps(meta)}, "files": files}


def _meta(views: int = 1, **fields: Any) -> dict[str, Any]:
    return {
        "robot_id": "r1",
        "mode": "new_room",
        "camera": CAMERA,
        "views": [
            {"heading_deg": 90.0 * i, "left": f"l{i}", "right": f"r{i}"} for i in range(views)
        ],
        **fields,
    }


GREY = np.full((240, 320), 128, dtype=np.uint8)


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(
        tmp_path_factory.mktemp("stereo"), max_stereo_views=4, max_image_side_px=400
    ) as c:
        yield c


BAD: list[tuple[str, dict[str, Any], dict[str, bytes], str]] = [
    ("meta missing", {}, {"l0": _png(GREY), "r0": _png(GREY)}, "meta"),
    ("image part missing", _meta(), {"l0": _png(GREY)}, "'r0'"),
    ("not an image", _meta(), {"l0": b"hello", "r0": _png(GREY)}, "PNG or JPEG"),
    ("pair of two sizes", _meta(), {"l0": _png(GREY), "r0": _png(GREY[:200])}, "one size"),
    (
        "image too large",
        _meta(),
        {"l0": _png(np.zeros((500, 320), np.uint8)), "r0": _png(np.zeros((500, 320), np.uint8))},
        "at most 400",
    ),
    ("too many views", _meta(views=5), {}, "at most 4"),
    (
        "baseline out of range",
        {**_meta(), "camera": {**CAMERA, "baseline_m": 5.0}},
        {"l0": _png(GREY), "r0": _png(GREY)},
        "baseline_m",
    ),
    (
        "principal point outside",
        {**_meta(), "camera": {**CAMERA, "cx": 900.0}},
        {"l0": _png(GREY), "r0": _png(GREY)},
        "principal point",
    ),
    (
        "negative focal length",
        {**_meta(), "camera": {**CAMERA, "fx": -1.0}},
        {"l0": _png(GREY), "r0": _png(GREY)},
        "fx",
    ),
    ("no views", {**_meta(), "views": []}, {}, "views"),
    ("unknown mode", _meta(mode="fly"), {"l0": _png(GREY), "r0": _png(GREY)}, "mode"),
]


@pytest.mark.parametrize(("case", "meta", "images", "hint"), BAD, ids=[b[0] for b in BAD])
def test_bad_stereo_upload_is_refused_and_changes_nothing(
    client: TestClient, case: str, meta: dict[str, Any], images: dict[str, bytes], hint: str
) -> None:
    before = dump(app_engine(client))
    kwargs = (
        _upload(meta, images)
        if meta
        else {"files": [(n, (n, d, "image/png")) for n, d in images.items()]}
    )
    r = client.post("/v1/scans/stereo", **kwargs)
    assert r.status_code == 422, r.text
    assert hint.lower() in r.json()["detail"].lower(), r.json()["detail"]
    assert dump(app_engine(client)) == before


def test_stereo_scan_of_a_simulated_room_founds_a_room(tmp_path: Path) -> None:
    render = pytest.importorskip("roomrec_core.sim.render")
    from roomrec_core import Pose2
    from roomrec_core.sim import make_room

    rng = np.random.default_rng(4)
    room = make_room(rng, width_m=6.0, depth_m=4.5)
    camera = render.default_camera(width=320, height=240)
    views = render.render_scan(
        room, Pose2(3.0, 2.2, 0.0), camera, rng, n_views=8, width=320, height=240
    )
    cam = {
        "fx": camera.fx,
        "fy": camera.fy,
        "cx": camera.cx,
        "cy": camera.cy,
        "baseline_m": camera.baseline_m,
        "height_m": camera.height_m,
    }
    meta = {
        "robot_id": "r1",
        "mode": "new_room",
        "camera": cam,
        "views": [
            {"heading_deg": math.degrees(v.heading_rad), "left": f"l{i}", "right": f"r{i}"}
            for i, v in enumerate(views)
        ],
    }
    images = {}
    for i, v in enumerate(views):
        images[f"l{i}"], images[f"r{i}"] = _png(v.left), _png(v.right)
    with make_client(tmp_path, keep_stereo_images=True) as c:
        r = c.post("/v1/scans/stereo", **_upload(meta, images))
        assert r.status_code == 201, r.text
        out = r.json()
        assert out["outcome"] == "new_room"
        scan = c.get(f"/v1/scans/{out['scan_id']}").json()
        assert scan["points"] is None and len(scan["segments"]) > 0
        assert c.get(f"/v1/rooms/{out['room_id']}").json()["n_points"] > 0
        # a stereo scan turns in place: its room knows the spot it was seen from
        from service.store import Store

        model = Store(app_engine(c)).get_room(out["room_id"]).model
        assert model.viewpoints_xy.tolist() == [[0.0, 0.0]]
        kept = dump(app_engine(c))["scan_images"]
        assert len(kept) == 2 * len(views)
