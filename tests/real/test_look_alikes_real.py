"""Look-alike places on real buildings: a known look-alike keeps ACES's mirrored arm from being
a recognition, so does a look-alike place the map knows, and the leave-out protocol on
freiburg-101 (slow)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from roomrec_core import RoomModel, decide
from roomrec_core.datasets.carmen import load_station_views
from roomrec_core.look_alikes import find_look_alikes
from roomrec_core.same_place import RoomMap
from roomrec_eval.carmen import evaluate
from roomrec_eval.truth import is_wrong


@pytest.mark.slow  # 5-10 s (reading the log)
def test_a_view_of_aces_that_fits_the_opposite_arm_best_is_ambiguous(
    carmen_log: Callable[[str], Path],
) -> None:
    views = {v.index: v for v in load_station_views(carmen_log("aces"))}
    # view 134 fits view 142 turned round (17 m off) at 0.98 of its cells, views 118 and 119
    # of its own place at 0.93 and 0.92: outside the statistical margin of the winner
    query, ids = views[134], (142, 118, 119)
    models = {i: RoomModel.from_points(views[i].points_xy) for i in ids}
    plain = decide(models, query.points_xy)
    assert plain.outcome == "recognized" and plain.room_id == 142 and plain.match is not None
    truth = views[142].world_from_scan.inverse() @ query.world_from_scan
    assert is_wrong(plain.match.pose, truth)  # the false recognition of the README
    # the map (the corrected poses) says 118 and 119 are not where they fit 142: look-alikes
    world_from_room = {i: views[i].world_from_scan for i in ids}
    look_alikes = find_look_alikes(models, building_from_room=world_from_room)
    assert {k.room_id for k in look_alikes[142]} & {118, 119}
    d = decide(models, query.points_xy, look_alikes=look_alikes)
    assert d.outcome == "ambiguous"
    assert len(d.discriminating) > 0


@pytest.mark.slow  # 5-10 s (reading the log)
def test_a_view_of_an_aces_hall_turned_round_is_ambiguous_with_the_map(
    carmen_log: Callable[[str], Path],
) -> None:
    views = {v.index: v for v in load_station_views(carmen_log("aces"))}
    # view 96 fits views 141 and 140 of the hall turned 180 degrees (6.6 m off) at 0.78 and
    # 0.76, and view 140 at its true pose at 0.71: outside the plain margin of 0.78 (0.72);
    # view 120 sees the true place (0.53 of the query) and looks like 141 turned round
    query, ids = views[96], (141, 140, 120)
    models = {i: RoomModel.from_points(views[i].points_xy) for i in ids}
    world_from_room = {i: views[i].world_from_scan for i in ids}
    look_alikes = find_look_alikes(models, building_from_room=world_from_room)
    assert any(k.room_id == 120 and k.overlap >= 0.7 for k in look_alikes[141])
    alone = decide(models, query.points_xy, look_alikes=look_alikes)
    assert alone.outcome == "recognized" and alone.room_id == 141 and alone.match is not None
    truth = views[141].world_from_scan.inverse() @ query.world_from_scan
    assert is_wrong(alone.match.pose, truth)
    # the map puts 141's and 140's turned fits at one place, and 140's other fit with 120's at
    # a place the look-alikes relate to it: 0.78 against 0.71 is within two standard errors of
    # the difference (209 cells)
    d = decide(models, query.points_xy, look_alikes=look_alikes, room_map=RoomMap(world_from_room))
    assert d.outcome == "ambiguous"
    assert len(d.discriminating) > 0


@pytest.mark.slow  # about 1 min
def test_leave_out_on_freiburg_makes_no_false_recognition_and_finds_most(
    carmen_log: Callable[[str], Path],
) -> None:
    report = evaluate(carmen_log("freiburg-101"), protocol="leave-out")
    assert report.false_recognitions == 0
    assert report.recall >= 0.85  # 41 of 46 (0.89) measured (36 before decide knew the map)
