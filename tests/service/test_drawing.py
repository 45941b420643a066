"""The drawing module with known answers: where things land in the SVG, what the scale bar
says, escaping; the health line's histogram quantiles."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from roomrec_core import Pose2
from roomrec_core.overlay import overlay
from service.dashboard.health import bucket_quantile, health
from service.drawing import (
    Link,
    Mark,
    RobotSpot,
    RoomPicture,
    building_svg,
    history_svg,
    overlay_svg,
    room_svg,
)
from service.drawing.svg import nice_length_m
from service.metrics import Metrics
from tests.support import placed_cells

SVG = "{http://www.w3.org/2000/svg}"
CELL = 0.3048


def _picture(points: list[list[float]], **kw: object) -> RoomPicture:
    pts = np.array(points, dtype=float)
    return RoomPicture(1, "room 1", pts, np.ones(len(pts)), CELL, **kw)  # type: ignore[arg-type]


def test_a_room_is_drawn_with_its_cells_axes_scale_bar_and_a_door() -> None:
    pic = _picture([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]], marks=(Mark("door", "hall", 2.0, 3.0),))
    root = ET.fromstring(room_svg(pic))
    cells = [e for e in root if e.tag == f"{SVG}rect" and e.get("fill", "").startswith("rgb")]
    assert len(cells) == 3
    # 100 units per metre, y up: the cell at (4, 3) is 1 m right of and 3 m above (0, 0)
    xy = sorted((float(c.get("x")), float(c.get("y"))) for c in cells)
    assert xy[2][0] - xy[0][0] == pytest.approx(400, abs=1)
    ys = sorted({y for _, y in xy})
    assert ys[1] - ys[0] == pytest.approx(300, abs=1)
    # the frame: 0.5 m margin plus half a cell round the points
    assert float(root.get("width")) == pytest.approx((4.0 + 2 * (0.5 + CELL / 2)) * 100, abs=1)
    groups = {g.get("class"): g for g in root.iter(f"{SVG}g")}
    assert {"axes", "scale", "legend", "mark"} <= set(groups)
    assert "".join(groups["scale"].itertext()) == "1 m"  # a round fifth of 5.1 m
    assert "door: hall" in "".join(groups["mark"].itertext())


def test_the_scale_bar_is_a_round_length() -> None:
    assert [nice_length_m(s) for s in (0.3, 5.1, 12.0, 40.0, 400.0)] == [
        0.05,
        1.0,
        2.0,
        5.0,
        50.0,
    ]


@given(st.floats(0.01, 1e5))
def test_the_scale_bar_is_at_most_a_fifth_and_more_than_a_twentieth(span_m: float) -> None:
    length = nice_length_m(span_m)
    assert span_m / 20 < length <= span_m / 5 * (1 + 1e-9)


def test_names_and_labels_are_escaped() -> None:
    pic = RoomPicture(
        1,
        "<script>alert(1)</script>",
        np.zeros((1, 2)),
        np.ones(1),
        CELL,
        (Mark("door", '"><img src=x>', 0.0, 0.0),),
    )
    text = room_svg(pic)
    ET.fromstring(text)  # well formed
    assert "<script>" not in text and "<img" not in text


def test_an_overlay_colours_the_cells_as_overlay_counts_them() -> None:
    model = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    pose = Pose2(1.0, 1.0, 0.5)
    scan = pose.inverse().apply(np.vstack([model, [[5.0, 5.0]]]))
    laid = overlay(model, scan, pose, radius_m=0.3)
    root = ET.fromstring(
        overlay_svg(
            _picture(model.tolist()),
            laid,
            room_from_scan=pose,
            discriminating_scan_xy=np.array([[0.0, 0.0]]),
        )
    )
    kinds = [c.get("class") for c in root.iter(f"{SVG}circle")]
    assert kinds.count("matched") == 3 and kinds.count("unmatched") == 1
    places = [p for p in root.iter(f"{SVG}path") if p.get("class") == "discriminating"]
    assert len(places) == 1
    # the place, given in the scan frame (its origin), is drawn where the pose puts it: 1 m
    # right of and 1 m above the room's origin (100 units a metre, y down), the diamond's
    # top half a cell above it
    axes = next(g for g in root.iter(f"{SVG}g") if g.get("class") == "axes")
    origin = next(axes.iter(f"{SVG}circle"))
    cx, cy = float(origin.get("cx", "nan")), float(origin.get("cy", "nan"))
    top = [float(v) for v in re.findall(r"-?\d+\.?\d*", places[0].get("d", ""))[:2]]
    assert top == pytest.approx([cx + 100.0, cy - 100.0 - CELL * 50], abs=0.2)


def test_the_building_places_each_room_at_its_pose() -> None:
    pts = np.array([[0.0, 0.0], [1.0, 0.0]])
    rooms = [RoomPicture(r, f"room {r}", pts, np.ones(2), CELL) for r in (1, 2)]
    placed = {1: Pose2(), 2: Pose2(10.0, 0.0, math.pi / 2)}
    root = ET.fromstring(
        building_svg(
            rooms,
            placed,
            links=[Link(1, 2, 7, "transition", True)],
            robots=[RobotSpot("r1", 2, Pose2(0.5, 0.0, 0.0), "r1: tracked")],
            room_href=lambda r: f"/dashboard/rooms/{r}",
        )
    )
    starts = {
        g.get("data-room"): placed_cells(g)
        for g in root.iter(f"{SVG}g")
        if g.get("class") == "room"
    }
    # room 1's two cells lie along x, room 2's (turned a quarter) along y, 1 m apart
    np.testing.assert_allclose(np.ptp(starts["1"], axis=0), [100, 0], atol=0.5)
    np.testing.assert_allclose(np.ptp(starts["2"], axis=0), [0, 100], atol=0.5)
    # room 2 is 10 m to the right of room 1; each cell is drawn from its lower-left corner
    # in its room's frame (-half a cell), which the quarter turn puts at +half a cell
    assert starts["2"][:, 0].min() - starts["1"][:, 0].min() == pytest.approx(
        1000 + 100 * CELL, abs=1
    )
    links = [a.get("href") for a in root.iter(f"{SVG}a")]
    assert links == ["/dashboard/rooms/1", "/dashboard/rooms/2"]
    edge = next(g for g in root.iter(f"{SVG}g") if g.get("class") == "edge")
    assert "7" in "".join(edge.itertext())
    assert [
        g.get("data-robot") for g in root.iter(f"{SVG}g") if g.get("class") == "robot-spot"
    ] == ["r1"]


def test_the_history_chart_draws_both_lines_or_says_there_is_nothing() -> None:
    root = ET.fromstring(history_svg([(0.0, 10, 10.0), (60.0, 30, 45.0), (120.0, 25, 40.0)]))
    classes = [p.get("class") for p in root.iter(f"{SVG}path")]
    assert "points" in classes and "weight" in classes
    assert "no version" in "".join(ET.fromstring(history_svg([])).itertext())


def test_bucket_quantiles_interpolate_as_histogram_quantile_does() -> None:
    buckets = [(0.01, 0.0), (0.1, 50.0), (1.0, 100.0), (math.inf, 100.0)]
    assert bucket_quantile(0.5, buckets) == pytest.approx(0.1)
    assert bucket_quantile(0.25, buckets) == pytest.approx(0.01 + 0.09 * 0.5)
    assert bucket_quantile(0.75, buckets) == pytest.approx(0.1 + 0.9 * 0.5)
    assert bucket_quantile(0.5, [(1.0, 0.0), (math.inf, 0.0)]) is None
    assert bucket_quantile(0.99, [(1.0, 1.0), (math.inf, 10.0)]) == 1.0  # in +Inf: the top
    with pytest.raises(ValueError, match="q must be"):
        bucket_quantile(1.5, buckets)


def test_health_reads_the_daemons_own_metrics() -> None:
    metrics = Metrics(count_rooms=lambda: 0)
    for seconds in (0.004, 0.02, 0.02, 0.03, 0.2):
        metrics.scan_seconds.observe(seconds)
    got = health(metrics.registry)
    assert got.scans == 5 and got.uptime_s >= 0
    (q50, p50), (q90, p90), _ = got.latency_ms
    assert (q50, q90) == (0.5, 0.9)
    assert p50 is not None and 10.0 < p50 <= 25.0  # the median lies in the 10-25 ms bucket
    assert p90 is not None and 100.0 < p90 <= 250.0
    assert got.recognition_ms[0] == (0.5, None)  # nothing recognized yet
