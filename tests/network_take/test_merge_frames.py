"""``puppet take merge`` copies the stage's ``/puppet/tf`` only where writing it anew
would give the same bytes; the benchmark's synthetic show merges like a recorded one."""

from __future__ import annotations

from pathlib import Path

import pytest
from takes import ensure_station_driver

import puppet.take.merge as merge
from puppet.benchmarks.show_takes import show_takes
from puppet.take import format as fmt
from puppet.take.merge import merge_takes
from puppet.take.reader import read_take
from puppet.take.verify import scan_take


@pytest.fixture(autouse=True)
def _station_driver() -> None:
    ensure_station_driver()


@pytest.fixture(scope="module")
def show(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return show_takes(tmp_path_factory.mktemp("show"), seconds=1.0)


def _frames(path: Path) -> list[tuple[int, bytes]]:
    return [(m.log_time, m.data) for t, m in scan_take(path).messages if t == fmt.TF]


def _all(path: Path) -> list[tuple[str, int, bytes]]:
    return [(t, m.log_time, m.data) for t, m in scan_take(path).messages if t != fmt.HEADER]


def test_copied_frames_are_the_ones_written_anew(
    show: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    copied = tmp_path / "copied.mcap"
    merge_takes([str(p) for p in show], copied)
    assert _frames(copied) == _frames(show[0])  # the stage's, as recorded
    monkeypatch.setattr(merge, "_same_frames", lambda stage, merged: False)
    anew = tmp_path / "anew.mcap"
    merge_takes([str(p) for p in show], anew)
    assert _all(copied) == _all(anew)  # every message, byte for byte
    assert len(_frames(anew)) == len(read_take(anew).times) == 100


def test_a_changed_rig_writes_the_frames_anew(show: list[Path], tmp_path: Path) -> None:
    config = tmp_path / "stage-v2.toml"
    text = (show[0].parent / "config.toml").read_text()
    config.write_text(text.replace("offset = [0.2, 0.8, 0]", "offset = [0.3, 0.8, 0]"))
    out = tmp_path / "v2.mcap"
    merge_takes([str(p) for p in show], out, config)
    stage, merged = _frames(show[0]), _frames(out)
    assert len(merged) == len(stage)
    assert all(a[0] == b[0] and a[1] != b[1] for a, b in zip(stage, merged, strict=True))


def test_a_station_take_is_read_without_its_poses(show: list[Path]) -> None:
    face = merge._classify(str(show[1]), salvage=False)[1].take
    assert len(face.times) == 0 and len(face.raw.value) > 0
    assert read_take(show[1]).times.size == 100  # it has them
