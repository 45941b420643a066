"""``roomrec demo`` end to end: a real daemon process, fed over HTTP, reports what it recognized."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from roomrec_eval.demo import DEFAULT_LOG
from roomrec_eval.truth import MAX_ERROR_M
from service.cli import main

pytestmark = pytest.mark.slow


def test_demo_reports_recognized_revisits_with_small_pose_errors(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert DEFAULT_LOG.is_file(), "examples/intel-corrected.log.gz is committed for the demo"
    db = tmp_path / "demo.db"
    code = main(["demo", "--db", str(db), "--explore-views", "12", "--lost-views", "4"])
    out = capsys.readouterr().out

    # The first three visits found the three rooms, in order.
    founded = re.findall(r"in the (\w+)\s*: new room (\d+)", out)
    assert founded[:3] == [("lab", "1"), ("office", "2"), ("store", "3")]
    room_of = {room_id: name for name, room_id in founded}
    # Revisits name a room founded in that same place, with a pose close to the truth.
    revisits = re.findall(r"in the (\w+)\s*: recognized room (\d+) .*: off by ([\d.]+) m", out)
    assert revisits, out
    for name, room_id, error_m in revisits:
        assert room_of[room_id] == name
        assert float(error_m) < MAX_ERROR_M
    assert "WRONG ROOM" not in out
    # The real log was fed and counted; the summary says nothing was wrongly recognized.
    assert re.search(r"real log, exploring: 12 scans -> .*new_room", out), out
    assert re.search(r"real log, lost robot: 4 scans ->", out), out
    assert "wrong recognitions (wrong room, or pose off by more than 0.5 m / 5 deg): 0" in out
    assert code == 0
    assert db.is_file()
