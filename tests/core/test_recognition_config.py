"""RecognitionConfig: the knobs of decide and match, defined once."""

from __future__ import annotations

import dataclasses
import inspect
import math
import pickle
from typing import Any

import pytest

from roomrec_core import RecognitionConfig, RoomModel, decide, match, recognize
from tests.core.test_recognize import ROOM, TRUTH, corridor


def test_the_signatures_defaults_are_the_configs() -> None:
    config = RecognitionConfig()
    params = inspect.signature(decide).parameters
    for f in dataclasses.fields(RecognitionConfig):
        assert params[f.name].default == getattr(config, f.name), f.name
    assert inspect.signature(match).parameters["radius_m"].default == config.radius_m
    assert (config.threshold, config.radius_m, config.prerank_keep) == (0.7, 0.3, 8)
    assert config.same_pose_rad == math.radians(5.0)


def test_a_config_gives_the_same_decision_as_the_same_knobs_as_arguments() -> None:
    models = {1: RoomModel.from_points(corridor()), 2: RoomModel.from_points(ROOM)}
    data = TRUTH.inverse().apply(ROOM)
    knobs = {"threshold": 0.6, "radius_m": 0.25, "rival_z": 3.0, "slide_ratio": 0.9}
    loose = decide(models, data, **knobs)
    given = decide(models, data, config=RecognitionConfig(**knobs))
    assert (loose.outcome, loose.room_id) == (given.outcome, given.room_id) == ("recognized", 2)
    assert loose.match == given.match and loose.candidates == given.candidates


def test_every_knob_of_a_config_reaches_the_fit(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[tuple[float, float]] = []
    real = recognize.match_hypotheses

    def spy(*args: Any, **kwargs: Any) -> tuple[recognize.Match, ...]:
        seen.append((kwargs["radius_m"], kwargs["min_fraction"]))
        return real(*args, **kwargs)

    monkeypatch.setattr(recognize, "match_hypotheses", spy)
    decide({1: RoomModel.from_points(ROOM)}, ROOM, config=RecognitionConfig(0.5, radius_m=0.2))
    assert seen == [(0.2, 0.8 * 0.5)]


def test_a_config_and_other_knobs_at_once_are_refused() -> None:
    models = {1: RoomModel.from_points(ROOM)}
    with pytest.raises(TypeError, match="not both"):
        decide(models, ROOM, 0.8, config=RecognitionConfig())
    with pytest.raises(TypeError, match="not both"):
        decide(models, ROOM, radius_m=0.5, config=RecognitionConfig())


@pytest.mark.parametrize("knobs", [{"threshold": 0.0}, {"threshold": 1.5}, {"radius_m": 0.0}])
def test_knobs_out_of_range_are_refused(knobs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=next(iter(knobs))):
        RecognitionConfig(**knobs)
    with pytest.raises(ValueError, match=next(iter(knobs))):
        decide({1: RoomModel.from_points(ROOM)}, ROOM, **knobs)


def test_a_config_is_frozen_and_picklable() -> None:
    config = RecognitionConfig(threshold=0.9)
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.threshold = 0.5
    assert pickle.loads(pickle.dumps(config)) == config
