"""Rooms (list, detail, rename, delete, pictures, annotations), the map and robots."""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from fastapi.testclient import TestClient
from PIL import Image

from tests.support import body, make_client, room_points


def _new_room(c: TestClient, seed: int, robot: str = "r1") -> int:
    pts = room_points(np.random.default_rng(seed))
    r = c.post("/v1/scans", json=body(pts, mode="new_room", robot_id=robot))
    room_id: int = r.json()["room_id"]
    return room_id


def test_rooms_list_is_an_envelope_with_the_contract_fields(client: TestClient) -> None:
    ids = [_new_room(client, s) for s in (1, 2)]
    out = client.get("/v1/rooms").json()
    assert out["count"] == 2 and [r["id"] for r in out["data"]] == ids
    assert set(out["data"][0]) == {
        "id",
        "name",
        "n_points",
        "version",
        "origin_scan_id",
        "created_at",
        "updated_at",
        "merged_into",
    }


def test_rename_and_delete_room(client: TestClient) -> None:
    a, b = _new_room(client, 1), _new_room(client, 2)
    r = client.patch(f"/v1/rooms/{a}", json={"name": "kitchen"})
    assert r.status_code == 200 and r.json()["name"] == "kitchen"
    assert client.get("/v1/map").json()["rooms"][0] == {"id": a, "name": "kitchen"}
    client.post(f"/v1/rooms/{b}/annotations", json={"kind": "door", "x": 1, "y": 1})
    assert client.delete(f"/v1/rooms/{b}").status_code == 204
    assert client.get(f"/v1/rooms/{b}").status_code == 404
    assert client.get("/v1/map").json()["edges"] == []  # its edge went with it
    assert client.get("/v1/robots/r1").json()["room_id"] is None


def test_delete_room_needs_the_admin_token_when_one_is_set(tmp_path: Path) -> None:
    with make_client(tmp_path, admin_token="s3cret") as c:
        good = {"Authorization": "Bearer s3cret"}
        pts = room_points(np.random.default_rng(1))
        room = c.post("/v1/scans", json=body(pts, mode="new_room"), headers=good).json()["room_id"]
        assert c.delete(f"/v1/rooms/{room}").status_code == 401
        bad = {"Authorization": "Bearer nope"}
        assert c.delete(f"/v1/rooms/{room}", headers=bad).status_code == 401  # not a credential
        assert c.delete(f"/v1/rooms/{room}", headers=good).status_code == 204


def test_annotations_are_added_listed_and_deleted(client: TestClient) -> None:
    room = _new_room(client, 1)
    a = client.post(
        f"/v1/rooms/{room}/annotations",
        json={"kind": "charger", "label": "dock 1", "x": 2.5, "y": -1.0},
    )
    assert a.status_code == 201
    ann = a.json()
    assert ann == {"id": ann["id"], "kind": "charger", "label": "dock 1", "x": 2.5, "y": -1.0}
    assert client.get(f"/v1/rooms/{room}").json()["annotations"] == [ann]
    assert client.delete(f"/v1/rooms/{room}/annotations/{ann['id']}").status_code == 204
    assert client.get(f"/v1/rooms/{room}").json()["annotations"] == []


def test_room_pictures_are_darker_where_heavier(client: TestClient) -> None:
    room = _new_room(client, 1)
    svg = client.get(f"/v1/rooms/{room}/image.svg")
    assert svg.status_code == 200 and svg.headers["content-type"].startswith("image/svg+xml")
    root = ET.fromstring(svg.text)
    cells = [e for e in root if e.tag.endswith("rect") and e.get("fill", "").startswith("rgb")]
    n_points = client.get(f"/v1/rooms/{room}").json()["n_points"]
    assert len(cells) == n_points
    png = client.get(f"/v1/rooms/{room}/image.png")
    assert png.headers["content-type"] == "image/png"
    img = np.asarray(Image.open(io.BytesIO(png.content)))
    assert img.min() == 0 and img.max() == 255  # equal weights: every cell black on white


def test_image_greys_follow_the_weights() -> None:
    from service.api.images import room_png

    pts = np.array([[0.0, 0.0], [3.0, 0.0]])
    png = room_png(pts, np.array([4.0, 1.0]), cell_size_m=0.3048, px_per_m=20)
    img = np.asarray(Image.open(io.BytesIO(png)))
    # Cells at x=0 and x=3 m: 0.5 m margin + half a cell from the left edge.
    row = img.shape[0] // 2
    left = img[row, int((0.5 + 0.3048 / 2) * 20)]
    right = img[row, int((3.5 + 0.3048 / 2) * 20)]
    assert left < right < 255


def test_map_edges_are_created_normalized_and_deleted(client: TestClient) -> None:
    a, b = _new_room(client, 1, "x"), _new_room(client, 2, "y")
    r = client.post("/v1/map/edges", json={"a": b, "b": a, "kind": "door"})
    assert r.status_code == 201
    edge = r.json()
    assert (edge["a"], edge["b"], edge["kind"], edge["traversals"]) == (a, b, "door", 0)
    assert client.post("/v1/map/edges", json={"a": a, "b": b, "kind": "door"}).status_code == 409
    assert client.get("/v1/map").json()["edges"] == [edge]
    assert client.delete(f"/v1/map/edges/{edge['id']}").status_code == 204
    assert client.get("/v1/map").json()["edges"] == []


def test_robot_reports_room_pose_and_last_scan(client: TestClient) -> None:
    room = _new_room(client, 1, "rover")
    out = client.get("/v1/robots/rover").json()
    assert out["robot_id"] == "rover" and out["room_id"] == room
    assert out["pose"] == {"x": 0.0, "y": 0.0, "theta": 0.0}
    assert out["last_scan_id"] == client.get("/v1/rooms").json()["data"][0]["origin_scan_id"]
    assert out["updated_at"].endswith("Z")
