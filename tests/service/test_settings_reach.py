"""Every ``ROOMREC_*`` setting changes what it says: it reaches the core call it configures.

The recognition settings are checked end to end (a scan through the app, a spy on the core
function the workers run); the settings the core mirrors are checked against the core's
defaults, so that a default is written once and a setting cannot drift from the stage it
configures.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import roomrec_core
from roomrec_core import Pose2, RecognitionConfig, tracking
from roomrec_core import model as core_model
from roomrec_core.model import MaintenanceConfig
from roomrec_core.odometry import OdometryTolerance
from service.settings import Settings
from tests.support import body, make_client, room_points, seen_from

# setting -> (the core's default configuration, its field)
MIRRORED: dict[str, tuple[object, str]] = {
    "recognition_threshold": (RecognitionConfig(), "threshold"),
    "match_radius_m": (RecognitionConfig(), "radius_m"),
    "odometry_base_m": (OdometryTolerance(), "base_m"),
    "odometry_base_rad": (OdometryTolerance(), "base_rad"),
    "odometry_drift_per_m": (OdometryTolerance(), "drift_per_m"),
    "odometry_drift_rad_per_m": (OdometryTolerance(), "drift_rad_per_m"),
    "half_life_s": (MaintenanceConfig(), "half_life_s"),
    "use_decay_factor": (MaintenanceConfig(), "use_decay_factor"),
    "recency_gain": (MaintenanceConfig(), "recency_gain"),
    "prune_below": (MaintenanceConfig(), "prune_below"),
    "merge_radius_m": (MaintenanceConfig(), "match_radius_m"),
}


def _spy(monkeypatch: pytest.MonkeyPatch, module: Any, name: str) -> list[dict[str, Any]]:
    """Record the keyword arguments of every call of ``module.name`` (still calling it)."""
    calls: list[dict[str, Any]] = []
    real = getattr(module, name)

    def spy(*args: Any, **kwargs: Any) -> Any:
        calls.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, spy)
    return calls


def _scans(client: Any, *, mode: str = "localize", lost: bool = False) -> None:
    """Found a room, then send another view of it (``mode``; ``lost``: with hint null, so
    that every room is searched by ``decide`` rather than the robot tracked); both must
    succeed."""
    pts = room_points(np.random.default_rng(7))
    first = client.post("/v1/scans", json=body(pts, mode="new_room"))
    assert first.status_code == 201, first.text
    extra: dict[str, Any] = {"hint": None} if lost else {}
    if mode == "extend_room":
        extra = {"hint": {"room_id": first.json()["room_id"]}}
    again = client.post(
        "/v1/scans", json=body(seen_from(pts[:50], Pose2(0.3, 0.1, 0.2)), mode=mode, **extra)
    )
    assert again.status_code == 201, again.text
    # a lost robot in a room of random points may be told it is ambiguous: what counts here is
    # the configuration its search got
    assert again.json()["outcome"] in (("recognized", "ambiguous") if lost else ("recognized",))


@pytest.mark.parametrize("how", ["arguments", "environment"])
def test_the_threshold_and_the_match_radius_reach_decide(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, how: str
) -> None:
    options = {"recognition_threshold": 0.9, "match_radius_m": 0.5}
    if how == "environment":
        for name, value in options.items():
            monkeypatch.setenv(f"ROOMREC_{name.upper()}", str(value))
    calls = _spy(monkeypatch, roomrec_core, "decide")
    steps = _spy(monkeypatch, tracking, "step")
    for lost in (True, False):
        with make_client(tmp_path / str(lost), **(options if how == "arguments" else {})) as c:
            _scans(c, lost=lost)
    assert calls, "the scan never reached roomrec_core.decide"
    assert all(call["config"] == RecognitionConfig(0.9, radius_m=0.5) for call in calls), calls
    assert steps, "the scan never reached the tracker"
    assert all((call["config"].threshold, call["config"].radius_m) == (0.9, 0.5) for call in steps)


def test_the_match_radius_reaches_match_in_extend_room(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = _spy(monkeypatch, roomrec_core, "match")
    with make_client(tmp_path, match_radius_m=0.45) as c:
        _scans(c, mode="extend_room")
    assert [call["radius_m"] for call in calls] == [0.45]


def test_the_merge_radius_reaches_the_merge_of_a_recognized_scan(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("ROOMREC_MERGE_RADIUS_M", "0.4")
    calls = _spy(monkeypatch, core_model, "merge_scan")
    with make_client(tmp_path) as c:
        _scans(c)
    assert [call["config"].match_radius_m for call in calls] == [0.4]


def test_at_the_defaults_each_stage_gets_the_cores_default(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Recognition at the core's 0.3 m, merges at one cell (0.3048 m): what the daemon used
    before ROOMREC_MATCH_RADIUS_M reached recognition."""
    decides = _spy(monkeypatch, roomrec_core, "decide")
    merges = _spy(monkeypatch, core_model, "merge_scan")
    with make_client(tmp_path / "tracked") as c:
        _scans(c)  # tracked: merged at once
    with make_client(tmp_path / "lost") as c:
        _scans(c, lost=True)  # lost: decided over every room, its merge pending
    assert decides and all(call["config"] == RecognitionConfig() for call in decides)
    assert decides[0]["config"].radius_m == 0.3
    assert [call["config"].match_radius_m for call in merges] == [0.3048]


def _built(s: Settings, core: object) -> object:
    """The core configuration of ``core``'s type that ``s`` builds."""
    builders = {
        RecognitionConfig: s.recognition_config,
        OdometryTolerance: s.odometry_tolerance,
        MaintenanceConfig: s.maintenance_config,
    }
    return builders[type(core)]()


@pytest.mark.parametrize("name", sorted(MIRRORED))
def test_a_mirrored_default_is_the_cores_and_the_setting_reaches_its_config(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    core, field = MIRRORED[name]
    assert Settings.model_fields[name].default == getattr(core, field)
    before = _built(Settings(_env_file=None), core)
    value = float(str(getattr(core, field) * 0.5 + 0.25))  # another valid value
    monkeypatch.setenv(f"ROOMREC_{name.upper()}", str(value))
    after = _built(Settings(_env_file=None), core)
    assert after == dataclasses.replace(before, **{field: value})
