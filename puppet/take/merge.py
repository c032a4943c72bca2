"""Merge station takes into one take of the stage: ``puppet take merge TAKE… --out OUT``.

In a multi-station show (docs/show.md) every station records its own devices
under the take name the stage broadcast, and the stage records its own. The
merged take holds every raw sample as the stage's pipeline names it — a
station's ``pad/jaw`` becomes ``face/pad/jaw``, the prefix being the stage's
``[[devices]] driver = "station"`` entry for that station — with receive times
re-based into the stage's clock by the recorded clock offsets, in receive-time
order. Its header carries the stage's config, so ``puppet take resolve``
re-solves it exactly as it would a take recorded on one machine.

A station that restarted during the take comes in parts (``T``, ``T-r2``)
that follow each other in time; they merge as one. Which input is which:
``NAME=PATH`` names a station; otherwise a take whose
recorded config has station devices is the stage, and one whose config has
``[network] station = "NAME"`` is that station. Samples the stage received
live from a merged station are dropped where the station's own record covers
(it has no network gaps) and kept before and after it (a station that joined
the take late). Clock offsets come from the stage's
``<station>/clock/offset_us`` channel (the station driver's estimate), else
from ``clock`` / ``take.sync`` events in either take (``offset_s`` = station
clock − stage clock), interpolated over time when the offset drifted; none
means the same clock.
"""

from __future__ import annotations

import datetime as _dt
import itertools
import json
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Message

from puppet.errors import TakeError
from puppet.take import format as fmt
from puppet.take.reader import (
    READ_TOPICS,
    Decoded,
    Take,
    decode_messages,
    scan_salvaging,
    take_from_scan,
)
from puppet.take.rigdata import skeleton_to_dict
from puppet.take.verify import Scan
from puppet.take.writer import TakeWriter

OFFSET_KINDS = ("clock", "take.sync")
_MERGED_TOPICS = (fmt.RAW, fmt.SOLVED, fmt.TARGETS, fmt.EVENTS)  # /tf is recomputed
CLOCK_SUFFIXES = ("/clock/offset_us", "/clock/rtt_us")
CLOCK_CHANNEL = "clock/offset_us"  # the station driver's estimate, stage − station, µs
STATION_DRIVER = "station"


@dataclass
class Offsets:
    """A station's clock offset over its own time: piecewise linear, held at the ends."""

    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    values: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        if len(self.times) == 0:
            return np.zeros_like(t)
        return np.asarray(np.interp(t, self.times, self.values))

    @property
    def mean(self) -> float:
        return float(np.mean(self.values)) if len(self.values) else 0.0


@dataclass
class Input:
    path: Path
    take: Take
    station: str | None  # None: the stage's own take
    messages: list[Decoded] = field(default_factory=list)
    """The messages merge uses, decoded once with the take (a station's: no poses)."""
    transforms: dict[int, Message] = field(default_factory=dict)
    """The k-th ``/puppet/solved`` message's ``/puppet/tf`` (written with it), not decoded."""
    prefix: str = ""
    offsets: Offsets = field(default_factory=Offsets)


@dataclass
class MergeReport:
    out: Path
    stations: dict[str, dict[str, Any]]
    samples: int
    dropped_live: int  # stage samples replaced by a station's own record
    stage: Path | None
    notes: list[str] = field(default_factory=list)
    ticks: int = 0  # solved ticks written (the stage's)

    def describe(self) -> str:
        parts = [
            f"{name} ({s['samples']} samples as {s['prefix']}/…, "
            + (f"offset {s['offset_s'] * 1e3:+.3f} ms" if s["offsets"] else "no clock offset")
            + ")"
            for name, s in self.stations.items()
        ]
        head = f"merged → {self.out}: {self.samples} raw samples; stations: " + ", ".join(parts)
        if self.stage is not None:
            head += f"; stage take {self.stage}"
        if self.dropped_live:
            head += f" ({self.dropped_live} live copies of station samples dropped)"
        return "\n".join([head, *self.notes])


def recorded_config(header: dict[str, Any]) -> dict[str, Any]:
    """The take's config as a TOML table ({} when it has none or it does not parse)."""
    text = header.get("config")
    if not isinstance(text, str):
        return {}
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return {}


def station_devices(table: dict[str, Any]) -> dict[str, str]:
    """station name → the stage's device name for it, from a config table."""
    found: dict[str, str] = {}
    devices = table.get("devices", [])
    for d in devices if isinstance(devices, list) else []:
        if isinstance(d, dict) and d.get("driver") == STATION_DRIVER and "name" in d:
            options = d.get("options", {})
            station = options.get("station", d["name"]) if isinstance(options, dict) else d["name"]
            found[str(station)] = str(d["name"])
    return found


STATION_TOPICS = frozenset((fmt.HEADER, fmt.RAW, fmt.EVENTS))
"""What merge takes from a station's take (not its own poses)."""


@dataclass
class _Read:
    take: Take
    messages: list[Decoded]
    transforms: dict[int, Message]


def _read(scan: Scan, topics: frozenset[str]) -> _Read:
    """The take and its intact messages on ``topics``, decoded once; ``/tf`` messages
    are not decoded (merge copies or writes them anew)."""
    messages = list(decode_messages(scan, topics))
    # TakeWriter.solved writes a tick's /tf right after its /solved, at the same log time.
    transforms: dict[int, Message] = {}
    solved, last = -1, None  # last: the message before, when it is a /solved one
    for topic, msg in scan.messages:
        if topic == fmt.TF and last is not None and last.log_time == msg.log_time:
            transforms[solved] = msg
        solved += topic == fmt.SOLVED
        last = msg if topic == fmt.SOLVED else None
    return _Read(take_from_scan(scan, messages), messages, transforms)


Classified = tuple[Path, _Read, "str | None"]


def _classify(spec: str, salvage: bool) -> Classified:
    """The take, read as its role needs: a station's without its own poses."""
    name, sep, rest = spec.partition("=")
    explicit = bool(sep) and "/" not in name and not name.endswith(".mcap")
    path = Path(rest if explicit else spec)
    if not path.exists():
        raise TakeError(f"no such take {path}")
    scan = scan_salvaging(path, salvage)
    first = next(decode_messages(scan, frozenset((fmt.HEADER,))), None)
    if first is None:  # not a take: the reader says so
        take_from_scan(scan)
    if explicit:
        return path, _read(scan, STATION_TOPICS), name
    table = recorded_config(first[2] if first is not None else {})
    if station_devices(table):
        return path, _read(scan, READ_TOPICS), None
    network = table.get("network", {})
    station = network.get("station") if isinstance(network, dict) else None
    if isinstance(station, str) and station:
        return path, _read(scan, STATION_TOPICS), station
    raise TakeError(
        f"{path}: cannot tell which station recorded it (its config has no "
        "[network] station and no station devices): name it as STATION=PATH"
    )


def _offsets(station: str, prefix: str, own: Take, stage: Take | None) -> Offsets:
    """The station's offsets over station time (station clock − stage clock).

    Best first: the stage's ``<prefix>/clock/offset_us`` channel (the station
    driver's min-RTT ping estimate, stage − station, at stage times); then
    ``clock`` events; then the ``take.sync`` events of the take control.
    """
    if stage is not None and f"{prefix}/{CLOCK_CHANNEL}" in stage.raw.names:
        t, us = stage.raw.series(f"{prefix}/{CLOCK_CHANNEL}")
        ok = np.isfinite(t) & np.isfinite(us)
        if np.any(ok):
            offset = -us[ok] * 1e-6
            order = np.argsort(t[ok] + offset, kind="stable")
            return Offsets((t[ok] + offset)[order], offset[order])
    for kind in OFFSET_KINDS:
        points: list[tuple[float, float]] = []
        for ev, from_stage in [(e, False) for e in own.events] + [
            (e, True) for e in (stage.events if stage is not None else [])
        ]:
            if ev.get("kind") != kind:
                continue
            data = ev.get("data") or {}
            if data.get("station", station) != station:
                continue
            try:
                off, t0 = float(data["offset_s"]), float(ev["t"])
            except (KeyError, TypeError, ValueError):
                continue
            if math.isfinite(off) and math.isfinite(t0):
                points.append((t0 + off if from_stage else t0, off))
        if points:
            arr = np.array(sorted(points), dtype=float)
            return Offsets(arr[:, 0], arr[:, 1])
    return Offsets()


def _header(stage: Input | None, config: Any, config_text: str | None, out: Path) -> dict[str, Any]:
    base = dict(stage.take.header) if stage is not None else {}
    for key in ("format", "format_version", "recovered"):
        base.pop(key, None)
    skeleton = config.skeleton()
    source = getattr(config, "source", None)
    devices = [
        {"name": d.name, "driver": d.driver, "options": {}} for d in getattr(config, "devices", ())
    ]
    header = {
        "software": fmt.software_version(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(),
        "devices": devices,
        **base,
        "name": out.stem,
        "rig": skeleton_to_dict(skeleton),
        "dofs": list(skeleton.dof_names),
    }
    if config_text is not None:
        header["config"] = config_text
        header["config_path"] = None if source is None else str(Path(source).resolve())
    header.setdefault("targets", [b.target for b in config.bindings])
    return header


def merge_takes(
    inputs: Sequence[str],
    out: Path,
    config_path: Path | None = None,
    salvage: bool = False,
) -> MergeReport:
    """Write the merged take ``out``; see the module doc."""
    from puppet.take.resolve import load_config

    if not inputs:
        raise TakeError("no takes to merge")
    if out.exists():
        raise TakeError(f"{out} already exists")
    classified = [_classify(spec, salvage) for spec in inputs]
    stages = [
        Input(p, r.take, None, r.messages, r.transforms) for p, r, s in classified if s is None
    ]
    if len(stages) > 1:
        raise TakeError(
            "more than one stage take: "
            + ", ".join(str(s.path) for s in stages)
            + " (name the station ones as STATION=PATH)"
        )
    stage = stages[0] if stages else None
    stations = [Input(p, r.take, s, r.messages) for p, r, s in classified if s is not None]
    _check_parts(stations)
    if config_path is None and stage is None:
        raise TakeError("no stage take among the inputs: pass --config STAGE.toml")
    config = load_config(stage.take.header if stage else {}, config_path)
    config_text = Path(config_path).read_text() if config_path is not None else None
    table = (
        tomllib.loads(config_text)
        if config_text is not None
        else recorded_config(stage.take.header if stage else {})
    )
    known = station_devices(table)
    for st in stations:
        assert st.station is not None
        if known and st.station not in known:
            raise TakeError(
                f"{st.path}: station {st.station!r} is not a station device of the stage config "
                f"(stations: {', '.join(sorted(known))})"
            )
        st.prefix = known.get(st.station, st.station)
        st.offsets = _offsets(st.station, st.prefix, st.take, stage.take if stage else None)
    header = _header(stage, config, config_text, out)
    notes: list[str] = []
    if stage is None:
        first = stations[0]
        wall = first.take.header.get(fmt.LOG_TIME_OFFSET)
        if wall is not None:  # wall − stage = (wall − station) + (station − stage)
            header[fmt.LOG_TIME_OFFSET] = int(wall) + fmt.to_ns(max(first.offsets.mean, 0.0))
        header.setdefault(
            "start_time",
            min(float(s.take.header.get("start_time", 0.0)) - s.offsets.mean for s in stations),
        )
    # Where a station's own take covers (stage time), it replaces the stage's live
    # copies; before it started (a station that joined late) and after, they stay.
    spans: dict[str, list[tuple[float, float]]] = {}
    for st in stations:
        recv = st.take.raw.receive_time
        if len(recv):
            rebased = recv - st.offsets(recv)
            span = (float(rebased.min()), float(rebased.max()))
            spans.setdefault(f"{st.prefix}/", []).append(span)
    raw: list[tuple[float, int, dict[str, Any]]] = []  # (first receive time, order, message)
    # (time, order, topic, message, the stage's /tf of a solved tick)
    rest: list[tuple[float, int, str, dict[str, Any], Message | None]] = []
    report_stations: dict[str, dict[str, Any]] = {}
    dropped = 0
    order = 0
    if stage is not None:
        solved = -1
        for topic, _msg, data in stage.messages:
            if topic not in _MERGED_TOPICS:
                continue
            solved += topic == fmt.SOLVED
            if topic == fmt.RAW:
                keep = [
                    _live_kept(c, float(rt), spans)
                    for c, rt in zip(data["channels"], data["receive_times"], strict=True)
                ]
                dropped += keep.count(False)
                if not any(keep):
                    continue
                data = _select(data, keep)
                data.pop("seq", None)  # the merged order is by time, not the stage's numbering
                raw.append((min(data["receive_times"]), order, data))
            elif topic in (fmt.SOLVED, fmt.TARGETS, fmt.EVENTS):
                if "raw_seq" in data:  # a copy: the take's events share these dicts
                    data = {k: v for k, v in data.items() if k != "raw_seq"}
                tf = stage.transforms.get(solved) if topic == fmt.SOLVED else None
                rest.append((float(data["t"]), order, topic, data, tf))
            order += 1
    for st in stations:
        count = 0
        for topic, _msg, data in st.messages:
            if topic not in (fmt.RAW, fmt.EVENTS):
                continue
            if topic == fmt.RAW:
                data = dict(data)
                recv = np.asarray(data["receive_times"], dtype=float)
                rebased = (recv - st.offsets(recv)).tolist()
                data["channels"] = [f"{st.prefix}/{c}" for c in data["channels"]]
                data["device"] = f"{st.prefix}/{data.get('device', '')}"
                data["receive_times"] = rebased
                data["t"] = rebased[-1]
                data.pop("seq", None)
                count += len(rebased)
                raw.append((min(rebased), order, data))
            elif topic == fmt.EVENTS:
                t = float(data["t"])
                t -= float(st.offsets(np.array([t]))[0])
                ev = dict(data.get("data") or {})
                if "device" in ev:
                    ev["device"] = f"{st.prefix}/{ev['device']}"
                ev.setdefault("station", st.station)
                rest.append((t, order, topic, {**data, "t": t, "data": ev}, None))
            order += 1
        assert st.station is not None
        entry = report_stations.setdefault(
            st.station, {"takes": [], "prefix": st.prefix, "samples": 0, "offsets": 0}
        )
        entry["takes"].append(str(st.path))
        entry["take"] = entry["takes"][0]
        entry["samples"] += count
        entry["offsets"] += len(st.offsets.values)
        entry["offset_s"] = (
            st.offsets.mean if len(st.offsets.values) else entry.get("offset_s", 0.0)
        )
        if not len(st.offsets.values):
            notes.append(
                f"  {st.station}: no clock offset recorded, its times are kept as they are"
            )
    raw.sort(key=lambda r: (r[0], r[1]))
    rest.sort(key=lambda r: (r[0], r[1]))
    names: dict[str, None] = dict.fromkeys(header.get("channels", []))
    for _, _, data in raw:
        names.update(dict.fromkeys(data["channels"]))
    header["channels"] = list(names)
    header["extra"] = {
        **(header.get("extra") or {}),
        "merged": {
            "from": [str(c[0]) for c in classified],
            "stage": None if stage is None else str(stage.path),
            "stations": report_stations,
        },
    }
    skeleton = config.skeleton()
    writer = TakeWriter(out, header, skeleton=skeleton)
    offset_ns = int(writer.header[fmt.LOG_TIME_OFFSET])
    copy_tf = stage is not None and _same_frames(stage.take.header, writer.header)
    samples = ticks = 0
    try:
        ri = 0
        for t, _, topic, data, tf in rest:
            while ri < len(raw) and raw[ri][0] <= t:
                samples += _write_raw(writer, raw[ri][2], offset_ns)
                ri += 1
            if topic == fmt.SOLVED:
                q = np.array([math.nan if v is None else v for v in data["q"]], dtype=float)
                writer.solved(
                    float(data["t"]),
                    q,
                    int(data.get("tick", 0)),
                    None,
                    data.get("stale"),
                    data.get("channels"),
                    transforms=not (copy_tf and tf is not None),
                )
                if copy_tf and tf is not None:  # what writing it anew would give
                    writer.copy(fmt.TF, tf.log_time, tf.data)
                ticks += 1
            else:
                writer.copy(topic, fmt.to_ns(t) + offset_ns, fmt.encode(data))
        for _, _, data in raw[ri:]:
            samples += _write_raw(writer, data, offset_ns)
        writer.finish()
    except BaseException:
        writer.discard()
        raise
    return MergeReport(
        out, report_stations, samples, dropped, None if stage is None else stage.path, notes, ticks
    )


def _same_frames(stage: dict[str, Any], merged: dict[str, Any]) -> bool:
    """Whether the stage's ``/tf`` is what the merged take's writer would write for the
    same joints: the same rig and log time offset, recorded by this software (its FK
    and frame layout)."""
    return (
        stage.get("software") == fmt.software_version()
        and stage.get(fmt.LOG_TIME_OFFSET) == merged.get(fmt.LOG_TIME_OFFSET)
        and stage.get("rig") == json.loads(fmt.encode(merged["rig"]))
    )


def _live_kept(channel: str, t: float, spans: dict[str, list[tuple[float, float]]]) -> bool:
    """Whether a stage sample stays: not a station's, a clock estimate, or outside its takes."""
    if channel.endswith(CLOCK_SUFFIXES):
        return True
    for prefix, parts in spans.items():
        if channel.startswith(prefix):
            return not any(lo <= t <= hi for lo, hi in parts)
    return True


def _check_parts(stations: Sequence[Input]) -> None:
    """One station may come in parts (it restarted during the take: ``T`` and ``T-r2``),
    which must not overlap in time; the same take twice, or overlapping ones, are refused."""
    by_station: dict[str, list[Input]] = {}
    for st in stations:
        assert st.station is not None
        by_station.setdefault(st.station, []).append(st)
    for name, parts in by_station.items():
        if len(parts) < 2:
            continue
        ranges = []
        for part in parts:
            t = part.take.raw.receive_time
            if len(t) == 0:
                raise TakeError(f"{part.path}: a second take of station {name!r} with no samples")
            ranges.append((float(t.min()), float(t.max()), part.path))
        ranges.sort()
        for (_, end, first), (start, _, second) in itertools.pairwise(ranges):
            if start <= end:
                raise TakeError(
                    f"station {name!r} twice over the same time: {first} and {second} "
                    "(parts of one station's take must follow each other)"
                )


def _select(data: dict[str, Any], keep: list[bool]) -> dict[str, Any]:
    out = dict(data)
    for key in ("channels", "values", "device_times", "receive_times"):
        if key in data and data[key] is not None:
            out[key] = [v for v, k in zip(data[key], keep, strict=True) if k]
    return out


def _write_raw(writer: TakeWriter, data: dict[str, Any], offset_ns: int) -> int:
    writer.copy(fmt.RAW, fmt.to_ns(float(data["receive_times"][-1])) + offset_ns, fmt.encode(data))
    return len(data["channels"])


def merge_and_resolve(
    inputs: Sequence[str],
    out: Path,
    config_path: Path | None = None,
    resolve: bool = False,
    salvage: bool = False,
) -> str:
    """``puppet take merge``: merge, then re-solve when asked or when nothing gave poses."""
    from puppet.take.resolve import resolve_take

    out = Path(out)
    if out.exists():
        raise TakeError(f"{out} already exists")
    if out.suffix != ".mcap":
        raise TakeError(f"--out {out}: a take is a .mcap file")
    raw_out = out.with_name(out.stem + ".merging.mcap")
    report = merge_takes(inputs, raw_out, config_path, salvage)
    try:
        if resolve or report.ticks <= 1:  # nothing gave poses: re-solve
            line = resolve_take(raw_out, out, config_path=config_path)
            report.notes.append(f"  {line.replace(str(raw_out), 'the merged samples')}")
            report.out = out
        else:
            raw_out.replace(out)
            report.out = out
    finally:
        raw_out.unlink(missing_ok=True)
    return report.describe()
