"""The write-back keeps a file's comments and layout and changes only the target keys."""

from __future__ import annotations

import difflib
import re
import tomllib
from pathlib import Path
from typing import Any

import pytest
from calib_helpers import RIG
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from puppet.calibrate import writeback
from puppet.config import load
from puppet.errors import ConfigError

comment_text = st.text(st.sampled_from("abc xyz-=[]{}#'\"é→0123"), max_size=20)
space = st.sampled_from(["", " ", "  ", "\t"])


@st.composite
def layouts(draw: st.DrawFn) -> tuple[str, list[str]]:
    """A valid config in a random layout; also the comment lines it has."""
    comments: list[str] = []

    def deco() -> str:
        out = ""
        for _ in range(draw(st.integers(0, 2))):
            if draw(st.booleans()):
                c = "#" + draw(comment_text)
                comments.append(c.strip())
                out += draw(space) + c + "\n"
            else:
                out += "\n"
        return out

    def kv(key: str, value: str) -> str:
        tail = ""
        if draw(st.booleans()):
            tail = draw(space) + " #" + draw(comment_text)
        return f"{draw(space)}{key}{draw(space)}={draw(space)} {value}{tail}\n"

    text = deco() + "[daemon]\n" + kv("rate_hz", "100") + deco()
    text += "[rig]\n" + kv("file", f'"{RIG}"') + deco()
    text += "[[mocks]]\n" + kv("name", '"pad"') + kv("kind", '"hid"') + deco()
    if draw(st.booleans()):  # text that looks like tables and keys, inside a string
        quote = draw(st.sampled_from(['"""', "'''"]))
        text += "[mocks.options]\n" + kv(
            "product", quote + "\n[[bindings]]\ndeadband = 1 # x\n" + quote
        )
    text += "[[devices]]\n" + kv("name", '"pad0"') + kv("driver", '"hid"') + deco()
    text += "[devices.options]\n" + kv("path", '"mock:pad"') + deco()
    text += "[[devices]]\n" + kv("name", '"arm"') + kv("driver", '"dynamixel"') + deco()
    text += "[devices.options]\n" + kv("port", '"/dev/null"') + kv("ids", '"1-3"')
    if draw(st.booleans()):  # a multi-line array whose lines look like headers
        text += kv("read", '[\n  "position",\n# [devices.options.joints.1]\n  "velocity"\n]')
    text += deco()
    for i in draw(st.sets(st.sampled_from([1, 2, 3]))):
        text += f"[devices.options.joints.{i}]\n" + kv("gear_ratio", "2.0") + deco()
    for target, channel in (
        ("head.y", "pad0/right_x"),
        ("jaw", "pad0/r2"),
        ("elbow_l", "arm/2/position"),
    ):
        text += (
            deco() + "[[bindings]]\n" + kv("target", f'"{target}"') + kv("channel", f'"{channel}"')
        )
        form = draw(st.sampled_from(["inline", "table", "none"]))
        if form == "inline":
            text += kv(
                "calibrate", "{ in_min = -1.0, in_max = 1.0, out_min = -5.0, out_max = 5.0 }"
            )
        smoothing = draw(
            st.sampled_from(["", '{ kind = "ema", alpha = 0.3 }', '{kind="one_euro", beta=0.2}'])
        )
        if smoothing:
            text += kv("smoothing", smoothing)
        if draw(st.booleans()):
            text += kv("deadband", "0.1")
        text += deco()
        if form == "table":
            text += "[bindings.calibrate]\n" + kv("in_min", "-1.0") + kv("in_max", "1.0") + deco()
    return text, comments


@st.composite
def binding_edits(draw: st.DrawFn) -> dict[int, dict[str, Any]]:
    edits: dict[int, dict[str, Any]] = {}
    for i in draw(st.sets(st.integers(0, 2), min_size=1)):
        lo = draw(st.floats(-10, -0.01))
        hi = draw(st.floats(0.01, 10))
        cal: dict[str, Any] = {"in_min": lo, "in_max": hi, "out_min": -3.0, "out_max": 3.0}
        cal["center"] = draw(st.sampled_from([None, 0.0]))
        e: dict[str, Any] = {"calibrate": cal}
        if draw(st.booleans()):
            e["deadband"] = draw(st.floats(0, 0.25))
        if draw(st.booleans()):
            e["smoothing"] = {
                "kind": "one_euro",
                "min_cutoff": draw(st.floats(0.5, 10)),
                "beta": 0.01,
            }
        edits[i] = e
    return edits


EDITED = re.compile(
    r"^\s*(deadband|calibrate|smoothing|in_min|in_max|center|out_min|out_max|zero|direction)\s*="
)


def _check_layout_kept(old: str, new: str, comments: list[str]) -> None:
    lines = new.splitlines()
    k = 0
    for c in comments:  # every comment survives, in order
        while k < len(lines) and c not in lines[k]:
            k += 1
        assert k < len(lines), f"comment lost: {c!r}"
    for line in difflib.ndiff(old.splitlines(), lines):
        if line.startswith("- "):  # only the edited keys' own lines changed
            assert EDITED.match(line[2:]), line


@given(layouts(), binding_edits())
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_binding_edits_keep_the_layout(
    tmp_path_factory: pytest.TempPathFactory,
    layout: tuple[str, list[str]],
    edits: dict[int, dict[str, Any]],
) -> None:
    old, comments = layout
    new = writeback.apply_binding_edits(old, edits)
    _check_layout_kept(old, new, comments)
    got, want = tomllib.loads(new), tomllib.loads(old)
    for i, e in edits.items():
        b = want["bindings"][i]
        cal = dict(b.get("calibrate", {}))
        cal.update({k: v for k, v in e["calibrate"].items() if v is not None})
        if e["calibrate"]["center"] is None:
            cal.pop("center", None)
        b["calibrate"] = cal
        if "deadband" in e:
            b["deadband"] = e["deadband"]
        if "smoothing" in e:
            old_s = b.get("smoothing", {})
            b["smoothing"] = {
                **(old_s if old_s.get("kind") == "one_euro" else {}),
                **e["smoothing"],
            }
    assert got == want
    path = tmp_path_factory.mktemp("wb") / "puppet.toml"
    path.write_text(new)
    load(path)  # through puppet's own loader


@given(
    layouts(),
    st.dictionaries(
        st.sampled_from([1, 2, 3]),
        st.tuples(st.integers(0, 4095), st.sampled_from([-1, 1])),
        min_size=1,
    ),
)
@settings(max_examples=80, deadline=None)
def test_joint_edits_keep_the_layout(
    tmp_path_factory: pytest.TempPathFactory,
    layout: tuple[str, list[str]],
    joints: dict[int, tuple[int, int]],
) -> None:
    old, comments = layout
    edits = {i: {"zero": z, "direction": d} for i, (z, d) in joints.items()}
    new = writeback.apply_joint_edits(old, 1, edits)
    _check_layout_kept(old, new, comments)
    got, want = tomllib.loads(new), tomllib.loads(old)
    table = want["devices"][1]["options"].setdefault("joints", {})
    for i, e in edits.items():
        table.setdefault(str(i), {}).update(e)
    assert got == want
    path = tmp_path_factory.mktemp("wb") / "puppet.toml"
    path.write_text(new)
    joints = load(path).devices[1].options.joints  # through puppet's own loader
    assert {
        int(k): (j.zero, j.direction) for k, j in joints.items() if int(k) in edits
    } == joints_in(edits)


def joints_in(edits: dict[int, dict[str, int]]) -> dict[int, tuple[int, int]]:
    return {i: (e["zero"], e["direction"]) for i, e in edits.items()}


def test_the_file_is_backed_up_and_replaced(tmp_path: Path) -> None:
    text = (Path(__file__).parents[2] / "configs" / "gamepad.toml").read_text()
    path = tmp_path / "gamepad.toml"
    path.write_text(text.replace('file = "demo.toml"', f'file = "{RIG}"'))
    original = writeback.Original.read(path)
    new = writeback.apply_binding_edits(original.text, {0: {"deadband": 0.03}})
    backup = writeback.write(original, new)
    assert backup == tmp_path / "gamepad.toml.bak" and backup.read_text() == original.text
    assert load(path).bindings[0].deadband == 0.03
    second = writeback.Original.read(path)
    backup2 = writeback.write(
        second, writeback.apply_binding_edits(second.text, {0: {"deadband": 0.04}})
    )
    assert backup2 != backup and backup.read_text() == original.text  # the first backup is kept


def test_a_symlinked_config_stays_a_link(tmp_path: Path) -> None:
    real = tmp_path / "dotfiles" / "puppet.toml"
    real.parent.mkdir()
    text = (Path(__file__).parents[2] / "configs" / "gamepad.toml").read_text()
    real.write_text(text.replace('file = "demo.toml"', f'file = "{RIG}"'))
    link = tmp_path / "puppet.toml"
    link.symlink_to(real)
    original = writeback.Original.read(link)
    backup = writeback.write(
        original, writeback.apply_binding_edits(original.text, {0: {"deadband": 0.03}})
    )
    assert link.is_symlink() and load(link).bindings[0].deadband == 0.03
    assert backup.parent == real.parent


def test_a_folder_we_cannot_write_is_one_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "c.toml"
    text = (Path(__file__).parents[2] / "configs" / "gamepad.toml").read_text()
    path.write_text(text.replace('file = "demo.toml"', f'file = "{RIG}"'))
    original = writeback.Original.read(path)
    new = writeback.apply_binding_edits(original.text, {0: {"deadband": 0.03}})

    def denied(*args: object, **kwargs: object) -> None:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(writeback.os, "replace", denied)
    with pytest.raises(ConfigError, match="Permission denied"):
        writeback.write(original, new)
    assert path.read_text() == original.text
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == ["c.toml", "c.toml.bak"]  # no temp file left
    monkeypatch.setattr(writeback.shutil, "copy2", denied)
    with pytest.raises(ConfigError, match="a backup beside the config"):
        writeback.write(original, new)


def test_a_file_edited_meanwhile_is_not_overwritten(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    text = (Path(__file__).parents[2] / "configs" / "gamepad.toml").read_text()
    path.write_text(text.replace('file = "demo.toml"', f'file = "{RIG}"'))
    original = writeback.Original.read(path)
    path.write_text(path.read_text() + "\n# my own edit\n")
    with pytest.raises(ConfigError, match="edited meanwhile"):
        writeback.write(
            original, writeback.apply_binding_edits(original.text, {0: {"deadband": 0.03}})
        )
    assert path.read_text().endswith("# my own edit\n")
    assert not (tmp_path / "c.toml.bak").exists()


def test_an_edit_that_makes_the_config_invalid_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    text = (Path(__file__).parents[2] / "configs" / "gamepad.toml").read_text()
    path.write_text(text.replace('file = "demo.toml"', f'file = "{RIG}"'))
    original = writeback.Original.read(path)
    bad = writeback.apply_binding_edits(original.text, {0: {"calibrate": {"center": 5.0}}})
    with pytest.raises(ConfigError, match="center"):
        writeback.write(original, bad)
    assert path.read_text() == original.text


def test_a_crlf_file_stays_crlf() -> None:
    text = (Path(__file__).parents[2] / "configs" / "gamepad.toml").read_text()
    crlf = text.replace("\n", "\r\n")
    new = writeback.apply_binding_edits(
        crlf, {2: {"deadband": 0.03, "smoothing": {"kind": "one_euro"}}}
    )
    assert "\n" not in new.replace("\r\n", "")
    assert new.replace("\r\n", "\n") == writeback.apply_binding_edits(
        text, {2: {"deadband": 0.03, "smoothing": {"kind": "one_euro"}}}
    )


def test_the_bundled_configs_round_trip_their_comments() -> None:
    root = Path(__file__).parents[2] / "configs"
    for name in ("gamepad.toml", "waldo-arm.toml", "demo.toml"):
        text = (root / name).read_text()
        cfg = tomllib.loads(text)
        n = len(cfg.get("bindings", []))
        edits = {i: {"deadband": 0.01} for i in range(n)}
        new = writeback.apply_binding_edits(text, edits)
        comments = [ln.strip() for ln in text.splitlines() if ln.strip().startswith("#")]
        _check_layout_kept(text, new, comments)
