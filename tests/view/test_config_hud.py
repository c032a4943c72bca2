"""The [view] section and the HUD text."""

from __future__ import annotations

import numpy as np
import pytest

from puppet.config.schema import Where
from puppet.errors import ConfigError
from puppet.rig import Skeleton
from puppet.sink import Event, Tick
from puppet.types import DeviceStatus, Health
from puppet.view.config import DEFAULT, parse_view_section
from puppet.view.hud import RecordState, hud_lines, rasterize

W = Where("demo.toml", "view")


def test_defaults_and_values(skeleton: Skeleton) -> None:
    s = parse_view_section({"width": 640, "camera": {"distance": 2.0}}, W, skeleton)
    assert s.width == 640 and s.height == DEFAULT.height
    assert s.orbit_camera().distance == 2.0
    assert s.camera_path() is None


def test_errors_name_key_and_suggest(skeleton: Skeleton) -> None:
    with pytest.raises(ConfigError, match=r"view\.widht.*did you mean 'width'"):
        parse_view_section({"widht": 640}, W, skeleton)
    with pytest.raises(ConfigError, match=r"view\.path\.follow.*did you mean 'head'"):
        parse_view_section({"path": {"position": [[0, 0, 1, 3]], "follow": "haed"}}, W, skeleton)
    with pytest.raises(ConfigError, match=r"view\.path\.position.*increasing"):
        parse_view_section({"path": {"position": [[1, 0, 1, 3], [0, 0, 1, 3]]}}, W, skeleton)
    with pytest.raises(ConfigError, match=r"view\.camera\.tilt_deg"):
        parse_view_section({"camera": {"tilt_deg": 120}}, W, skeleton)


def test_path_section_builds_a_level_camera_path(skeleton: Skeleton) -> None:
    table = {
        "path": {
            "position": [[0, 0, 1.5, 4], [4, 4, 1.5, 0]],
            "follow": "head",
            "look_at": [[0, 0, 0.1, 0]],
            "fov_deg": [[0, 35], [4, 45]],
            "cuts": [3.0],
        }
    }
    path = parse_view_section(table, W, skeleton).camera_path()
    assert path is not None and path.cuts == (3.0,)
    head = np.array([0.0, 1.6, 0.0])
    cam = path.camera(1.0, subject=head)
    assert cam.roll == 0.0
    assert cam.project((head + np.array([0, 0.1, 0]))[None], 100, 100)[0, :2] == pytest.approx(
        [50, 50]
    )


def _tick() -> Tick:
    devices = (
        DeviceStatus("waldo", "dynamixel", Health.OK, 0.0, "", 100, 0, 0, 250.0),
        DeviceStatus("pad", "hid", Health.FAULT, 0.0, "bus-off", 5, 3, 1, 0.0),
    )
    return Tick(7, 1.0, np.zeros(1), np.zeros((1, 4, 4)), np.zeros(0),
                np.array([0.25, 1.5]), np.array([True, False]), devices)  # fmt: skip


def test_hud_shows_health_channels_loop_and_recording() -> None:
    rec = RecordState()
    rec.feed([Event("record_start", 0.0, {"take": "take-042"})])
    lines = hud_lines(_tick(), ["waldo/1/position", "pad/x"], [], {"achieved_hz": 249.9,
                      "lateness_us_p99": 31.0, "overruns": 2}, rec)  # fmt: skip
    text = [t for t, _ in lines]
    assert "REC" in text[0] and "take-042" in text[0]
    assert any("waldo" in t and "ok" in t for t in text)
    assert any("pad" in t and "fault" in t and "bus-off" in t for t in text)
    assert any("249.9 Hz" in t and "overruns 2" in t for t in text)
    assert any("waldo/1/position" in t and "+0.250" in t for t in text)
    assert any("pad/x" in t and "stale" in t for t in text)
    rec.feed([Event("record_stop", 2.0)])
    assert "stopped" in hud_lines(None, [], [], None, rec)[0][0]


def test_hud_key_channels_choose_what_shows() -> None:
    lines = hud_lines(_tick(), ["waldo/1/position", "pad/x"], ["pad/x", "nope/y"], None,
                      RecordState())  # fmt: skip
    text = " ".join(t for t, _ in lines)
    assert "pad/x" in text and "nope/y" in text and "waldo/1/position" not in text


def test_rasterized_hud_is_premultiplied_rgba() -> None:
    img = rasterize([("hello", (255, 255, 255)), ("world", (255, 0, 0))])
    assert img.dtype == np.uint8 and img.shape[2] == 4 and img.shape[0] > 20
    assert np.all(img[..., :3] <= img[..., 3:4])
    assert img[..., 0].max() > 200  # text was drawn
