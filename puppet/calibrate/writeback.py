"""Write calibration results into a config file, keeping its comments and layout (tomlkit).

Only the keys a flow changed are touched: a binding's ``calibrate``,
``deadband`` and ``smoothing``; a Dynamixel device's
``[devices.options.joints.N]`` entries. The edited text is validated through
puppet's own loader before anything is written; the original is copied beside
it first, and the new file replaces it atomically.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import tempfile
import time
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomlkit

from puppet.config.files import parse_toml
from puppet.config.loader import from_dict
from puppet.errors import ConfigError

Edits = Mapping[str, Any]


@dataclass(frozen=True)
class Original:
    """A config file as read before the flow: its text and a digest to spot later edits."""

    path: Path
    text: str
    digest: str

    @classmethod
    def read(cls, path: Path) -> Original:
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(str(path), "", "a readable UTF-8 TOML file", str(exc)) from None
        return cls(path, text, _digest(text))


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\[\]#]+?)\s*\]\]?\s*(?:#.*)?$")
_KEYLINE = re.compile(r"^(\s*)(\"[^\"]*\"|'[^']*'|[A-Za-z0-9_-]+)\s*=")


@dataclass
class _Section:
    """A table header's line and the lines up to the next header."""

    path: tuple[str, ...]
    array: bool
    start: int  # the header's line (-1: the root table)
    end: int  # one past the last line


def _split_key(text: str) -> tuple[str, ...]:
    return tuple(part.strip().strip("\"'") for part in text.split("."))


def _top_level(lines: list[str]) -> list[bool]:
    """Which lines start outside any string, array or inline table (where a key or header can be)."""
    top: list[bool] = []
    depth = 0
    ml = ""  # the delimiter of the multi-line string we are in
    for line in lines:
        top.append(depth == 0 and not ml)
        k, n = 0, len(line)
        while k < n:
            if ml:
                if ml == '"""' and line[k] == "\\":
                    k += 2
                    continue
                if line.startswith(ml, k):
                    ml, k = "", k + 3
                    continue
                k += 1
                continue
            c = line[k]
            if c == "#":
                break
            if line.startswith('"""', k) or line.startswith("'''", k):
                ml, k = line[k : k + 3], k + 3
                continue
            if c in "\"'":
                k += 1
                while k < n and line[k] != c:
                    k += 2 if c == '"' and line[k] == "\\" else 1
                k += 1
                continue
            if c in "[{":
                depth += 1
            elif c in "]}":
                depth = max(0, depth - 1)
            k += 1
    return top


def _sections(lines: list[str]) -> list[_Section]:
    found = [_Section((), False, -1, len(lines))]
    for n, (line, top) in enumerate(zip(lines, _top_level(lines))):
        m = _HEADER.match(line) if top else None
        if m:
            found[-1].end = n
            found.append(_Section(_split_key(m.group(2)), m.group(1) == "[[", n, len(lines)))
    return found


def _entry(sections: list[_Section], array: str, index: int) -> list[_Section]:
    """The sections of element ``index`` of ``[[array]]``: its header and its sub-tables."""
    count = -1
    out: list[_Section] = []
    for sec in sections:
        if sec.array and sec.path == (array,):
            count += 1
            if count == index:
                out.append(sec)
                continue
        if out:
            if sec.path[:1] == (array,) and not sec.array:
                out.append(sec)
            else:
                break
    return out


def _find_key(lines: list[str], sec: _Section, key: str) -> int:
    top = _top_level(lines)
    for n in range(sec.start + 1, sec.end):
        m = _KEYLINE.match(lines[n]) if top[n] else None
        if m and m.group(2).strip("\"'") == key:
            return n
    return -1


def _last_value_line(lines: list[str], sec: _Section) -> int:
    """The line after which a new key goes: the last that is neither blank nor a comment."""
    last = sec.start
    top = _top_level(lines)
    for n in range(sec.start + 1, sec.end):
        stripped = lines[n].strip()
        if not top[n] or (stripped and not stripped.startswith("#")):
            last = n
    return last


def render(value: Any) -> str:
    """A TOML value as text; a mapping as a one-line inline table."""
    if isinstance(value, Mapping):
        inner = ", ".join(f"{k} = {render(v)}" for k, v in value.items() if v is not None)
        return "{ " + inner + " }" if inner else "{}"
    return str(tomlkit.item(value).as_string())


def _merged(old: Mapping[str, Any] | None, new: Mapping[str, Any]) -> dict[str, Any]:
    """``old`` with ``new``'s keys set (None removes); a new ``kind`` starts afresh."""
    if old is None or ("kind" in new and old.get("kind", "none") != new["kind"]):
        base: dict[str, Any] = {}
    else:
        base = dict(old)
    for k, v in new.items():
        if v is None:
            base.pop(k, None)
        else:
            base[k] = v
    return base


def _set_line(lines: list[str], n: int, value: Any) -> None:
    """Replace the value on line ``n``, keeping the key, its spacing and a trailing comment."""
    line = lines[n].rstrip("\n")
    eq = line.index("=")
    head = line[: eq + 1]
    rest = line[eq + 1 :]
    lead = rest[: len(rest) - len(rest.lstrip())] or " "
    comment = ""
    try:
        item = tomlkit.parse(line.strip()).body[0][1]
        trivia = item.trivia
        if trivia.comment:
            comment = trivia.comment_ws + trivia.comment
    except Exception:  # a line tomlkit cannot read alone: keep no comment rather than guess
        comment = ""
    lines[n] = head + lead + render(value) + comment + "\n"


def _edit_table(
    lines: list[str],
    own: _Section,
    subs: list[_Section],
    key: str,
    value: Any,
    inserts: list[tuple[int, str]],
) -> None:
    """Set ``key`` (a scalar, or a mapping merged into a table) in the table ``own``."""
    n = _find_key(lines, own, key)
    if n >= 0:
        if isinstance(value, Mapping):
            old = tomllib.loads(lines[n].strip()).get(key)
            value = _merged(old if isinstance(old, dict) else None, value)
        _set_line(lines, n, value)
        return
    sub = next((s for s in subs if s.path[-1:] == (key,) and s.path[:-1] == own.path), None)
    if sub is not None and isinstance(value, Mapping):
        text = "".join(lines[sub.start + 1 : sub.end])
        old = tomllib.loads(text)
        merged = _merged(old, value)
        for k in old:
            if k not in merged:
                m = _find_key(lines, sub, k)
                if m >= 0:
                    lines[m] = ""
        for k, v in merged.items():
            if k in old and old[k] == v:
                continue
            m = _find_key(lines, sub, k)
            if m >= 0 and k in old:
                _set_line(lines, m, v)
            else:
                inserts.append((_last_value_line(lines, sub), f"{k} = {render(v)}\n"))
        return
    if isinstance(value, Mapping):
        value = _merged(None, value)
    inserts.append((_last_value_line(lines, own), f"{key} = {render(value)}\n"))


def _apply_inserts(lines: list[str], inserts: list[tuple[int, str]]) -> str:
    """Insert each text after its line (in the order given for the same line)."""
    by_line: dict[int, list[str]] = {}
    for n, text in inserts:
        by_line.setdefault(n, []).append(text)
    out: list[str] = []
    for text in by_line.get(-1, []):
        out.append(text)
    for n, line in enumerate(lines):
        if by_line.get(n) and line and not line.endswith("\n"):
            line += "\n"
        out.append(line)
        out.extend(by_line.get(n, []))
    return "".join(out)


def _crlf(text: str) -> bool:
    """Every line ends in CRLF (a Windows editor's file): edit it as LF, give it back as CRLF."""
    return "\r\n" in text and "\n" not in text.replace("\r\n", "")


def apply_binding_edits(text: str, edits: Mapping[int, Edits], file: str = "config") -> str:
    """``text`` with ``[[bindings]]`` number ``i`` given the keys in ``edits[i]``.

    A mapping value (``calibrate``, ``smoothing``) is merged into the table that
    is there, inline or not (a key mapped to None is removed; a ``smoothing``
    of another kind replaces it); a scalar replaces the value. Every other line
    stays as it was: comments, blank lines, spacing, the order of tables."""
    if _crlf(text):
        lf = apply_binding_edits(text.replace("\r\n", "\n"), edits, file)
        return lf.replace("\n", "\r\n")
    lines = text.splitlines(keepends=True)
    sections = _sections(lines)
    inserts: list[tuple[int, str]] = []
    for i, values in edits.items():
        entry = _entry(sections, "bindings", i)
        if not entry:
            raise ConfigError(file, f"bindings[{i}]", "an existing [[bindings]] table")
        for key, value in values.items():
            _edit_table(lines, entry[0], entry[1:], key, value, inserts)
    new = _apply_inserts(lines, inserts)
    _expect(text, new, file, lambda data: _expected_bindings(data, edits))
    return new


def apply_joint_edits(
    text: str, device_index: int, joints: Mapping[int, Edits], file: str = "config"
) -> str:
    """``text`` with ``[devices.options.joints.N]`` of device ``device_index`` set.

    A joint's table is edited where it is; a missing one is added after the
    device's last table."""
    if _crlf(text):
        lf = apply_joint_edits(text.replace("\r\n", "\n"), device_index, joints, file)
        return lf.replace("\n", "\r\n")
    lines = text.splitlines(keepends=True)
    sections = _sections(lines)
    entry = _entry(sections, "devices", device_index)
    if not entry:
        raise ConfigError(file, f"devices[{device_index}]", "an existing [[devices]] table")
    inserts: list[tuple[int, str]] = []
    options = next((s for s in entry if s.path == ("devices", "options")), None)
    if options is not None and _find_key(lines, options, "joints") >= 0:
        raise ConfigError(
            file, f"devices[{device_index}].options.joints",
            "[devices.options.joints.N] tables (an inline joints = {…} is not edited)",
        )  # fmt: skip
    tail = max(_last_value_line(lines, s) for s in entry)
    added: list[tuple[int, str]] = []  # after the edits that share the tail line
    for dxl_id in sorted(joints):
        path = ("devices", "options", "joints", str(dxl_id))
        sec = next((s for s in entry if s.path == path), None)
        if sec is not None:
            for key, value in joints[dxl_id].items():
                _edit_table(lines, sec, [], key, value, inserts)
            continue
        body = "".join(f"{k} = {render(v)}\n" for k, v in joints[dxl_id].items() if v is not None)
        added.append((tail, f"[devices.options.joints.{dxl_id}]\n{body}"))
    new = _apply_inserts(lines, inserts + added)
    _expect(text, new, file, lambda data: _expected_joints(data, device_index, joints))
    return new


def _expected_bindings(data: dict[str, Any], edits: Mapping[int, Edits]) -> None:
    for i, values in edits.items():
        binding = data["bindings"][i]
        for key, value in values.items():
            if isinstance(value, Mapping):
                old = binding.get(key)
                binding[key] = _merged(old if isinstance(old, dict) else None, value)
            elif value is None:
                binding.pop(key, None)
            else:
                binding[key] = value


def _expected_joints(data: dict[str, Any], device: int, joints: Mapping[int, Edits]) -> None:
    table = data["devices"][device].setdefault("options", {}).setdefault("joints", {})
    for dxl_id, values in joints.items():
        table[str(dxl_id)] = _merged(table.get(str(dxl_id)), values)


def _expect(old: str, new: str, file: str, change: Any) -> None:
    """The edited text must read as the old one with exactly the intended change."""
    want = tomllib.loads(old)
    change(want)
    try:
        got = tomllib.loads(new)
    except ValueError as exc:
        raise ConfigError(file, "", "an edit that keeps the file valid TOML", str(exc)) from None
    if got != want:
        raise ConfigError(
            file, "", "a layout this tool can edit",
            hint="the edit did not come out as intended; nothing written",
        )  # fmt: skip


def validate(text: str, source: Path) -> None:
    """The edited text must load through puppet's loader as the original did."""
    from_dict(parse_toml(text, str(source)), source)


def backup_path(path: Path) -> Path:
    """``NAME.bak`` beside the file, or ``NAME.<time>.bak`` when that exists already."""
    plain = path.with_name(path.name + ".bak")
    if not plain.exists():
        return plain
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return path.with_name(f"{path.name}.{stamp}.bak")


def write(original: Original, text: str) -> Path:
    """Back the file up, then replace it with ``text``; returns the backup's path.

    Refuses (ConfigError) when the file changed since it was read: the user's
    edit wins over the calibration. A symlinked config is written through the
    link (the link stays a link)."""
    validate(text, original.path)  # as puppet will load it: relative paths from the link's folder
    path = original.path.resolve()
    try:
        now = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(path), "", "a readable file", str(exc)) from None
    if _digest(now) != original.digest:
        raise ConfigError(
            str(path), "", "the file as it was when calibration started",
            hint="it was edited meanwhile; nothing written, calibrate again",
        )  # fmt: skip
    backup = backup_path(path)
    try:
        shutil.copy2(path, backup)
    except OSError as exc:
        raise ConfigError(
            str(backup), "", "a backup beside the config", exc.strerror or str(exc),
            hint="nothing written",
        ) from None  # fmt: skip
    tmp = ""
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        shutil.copymode(path, tmp)
        os.replace(tmp, path)
    except OSError as exc:
        raise ConfigError(
            str(path), "", "a config file we can replace", exc.strerror or str(exc),
            hint=f"not written; the backup {backup.name} is a copy of it",
        ) from None  # fmt: skip
    finally:
        if tmp:
            Path(tmp).unlink(missing_ok=True)
    return backup
