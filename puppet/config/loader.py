"""Read a TOML config file into a validated :class:`~puppet.config.model.Config`."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from puppet import registry
from puppet.clock import MONOTONIC
from puppet.config.files import read_toml
from puppet.config.model import (
    BindingConfig,
    Config,
    DaemonConfig,
    DeviceConfig,
    JointConfig,
    MockConfig,
    OutputConfig,
    RigConfig,
    TargetSection,
    WatchesDevices,
)
from puppet.config.schema import Where, array_of_tables, convert, parse, reject_unknown, suggest
from puppet.errors import ConfigError, RegistryError
from puppet.rig.skeleton import JointKind, JointSpec, Skeleton

CORE_SECTIONS = ("daemon", "rig", "mocks", "devices", "bindings", "outputs")
DEVICE_KEYS = (
    "name",
    "driver",
    "options",
    "enabled",
    "stale_after_s",
    "read_timeout_s",
    "backoff_max_s",
)


def default_config_path() -> Path:
    """The embedded demo (``configs/demo.toml``, shipped inside the package)."""
    return (Path(__file__).resolve().parent.parent / "data" / "demo.toml").resolve()


def load(path: str | Path | None = None) -> Config:
    """Load and validate a config; raises :class:`ConfigError` naming file and key."""
    source = Path(path) if path is not None else default_config_path()
    data = read_toml(source)
    return from_dict(data, source)


def from_dict(data: dict[str, Any], source: Path) -> Config:
    where = Where(str(source))
    known = list(CORE_SECTIONS) + registry.names("section")
    reject_unknown(data, known, where)

    daemon = parse(DaemonConfig, data.get("daemon", {}), where.key("daemon"))
    from puppet.character.model import is_character_rig
    from puppet.character.rig import character_rig, with_springs  # they import the config model

    rig_table, rig_where = _rig_table(data.get("rig", {}), where.key("rig"))
    character = None
    if is_character_rig(rig_table):  # a glTF/VRM/URDF figure: the rig comes from the file
        character, rig = character_rig(rig_table, rig_where)
        data = with_springs(data, character, rig_table, rig_where, rig)  # a VRM's spring bones
    else:
        rig = parse(RigConfig, rig_table, rig_where)
    if not rig.joints:
        raise rig_where.key("joints").error("at least one joint", "none")
    skeleton = build_skeleton(rig, rig_where)

    mocks = tuple(
        _named(MockConfig, t, where.key("mocks").index(i), "mockserver", "kind")
        for i, t in enumerate(_array(data, "mocks", where))
    )
    devices = tuple(
        _device(t, where.key("devices").index(i))
        for i, t in enumerate(_array(data, "devices", where))
    )
    outputs = tuple(
        _named(OutputConfig, t, where.key("outputs").index(i), "output", "kind")
        for i, t in enumerate(_array(data, "outputs", where))
    )
    for group, key in ((mocks, "mocks"), (devices, "devices"), (outputs, "outputs")):
        _unique([m.name for m in group], where.key(key))
    _check_watched(outputs, devices, where.key("outputs"))

    sections: dict[str, Any] = {}
    for name in registry.names("section"):
        if name in data:
            try:
                parser = registry.load("section", name)
            except RegistryError as exc:
                raise where.key(name).error(
                    "a section this installation supports", hint=str(exc)
                ) from None
            sections[name] = parser(data[name], where.key(name), skeleton)
    if character is not None:  # its blend shapes are binding targets; the viewer draws it
        sections["character"] = character

    bindings = tuple(
        parse(BindingConfig, t, where.key("bindings").index(i))
        for i, t in enumerate(_array(data, "bindings", where))
    )
    _check_bindings(bindings, skeleton, devices, sections, where.key("bindings"))
    _check_channels(bindings, devices, where.key("bindings"))
    config = Config(
        source, daemon, rig, skeleton, mocks, devices, bindings, outputs, sections, data
    )
    for i, o in enumerate(outputs):  # an output that names joints or channels checks them
        check = getattr(registry.load("output", o.kind), "check_config", None)
        if check is not None:
            check(o.options, config, where.key("outputs").index(i).key("options"))
    return config


def _rig_table(table: Any, where: Where) -> tuple[dict[str, Any], Where]:
    """``[rig] file = "rigs/x.toml"`` includes a rig file (its ``[rig]`` or top level)."""
    if not isinstance(table, dict):
        raise where.error("a table", table)
    from puppet.character.model import is_character_rig

    if "file" not in table or is_character_rig(table):
        return table, where
    extra = set(table) - {"file"}
    if extra:
        raise where.key(sorted(extra)[0]).error(
            "only 'file' when a rig file is included", "more keys"
        )
    path = Path(table["file"]) if isinstance(table["file"], str) else None
    if path is None:
        raise where.key("file").error("a path (string)", table["file"])
    path = path if path.is_absolute() else where.base_dir / path
    try:
        data = read_toml(path)
    except ConfigError as exc:  # say which config named the rig file
        hint = f"the rig file that {where.file} names in {where.key('file').path}"
        raise ConfigError(exc.file, exc.key, exc.expected, exc.found, exc.hint or hint) from None
    inner = data.get("rig", data)
    return inner, Where(str(path), "rig" if "rig" in data else "")


def build_skeleton(rig: RigConfig, where: Where) -> Skeleton:
    """Joint configs (degrees) → the immutable Skeleton (radians)."""
    try:
        return Skeleton([_joint_spec(j) for j in rig.joints])
    except ValueError as exc:
        raise where.key("joints").error("a valid joint tree", hint=str(exc)) from None


def _joint_spec(j: JointConfig) -> JointSpec:
    kind = JointKind(j.kind)
    # Translations (prismatic, a free joint's first three dofs) stay in metres.
    n_trans = {JointKind.FREE: 3, JointKind.PRISMATIC: 1}.get(kind, 0)

    def internal(k: int, v: float) -> float:
        return v if k < n_trans else math.radians(v)

    return JointSpec(
        name=j.name,
        parent=j.parent or None,
        offset=j.offset,
        kind=kind,
        axis=j.axis,
        order=j.order,
        limits=tuple((internal(k, lo), internal(k, hi)) for k, (lo, hi) in enumerate(j.limits)),
        rest=tuple(internal(k, v) for k, v in enumerate(j.rest)),
    )


def _array(data: dict[str, Any], key: str, where: Where) -> list[Any]:
    return array_of_tables(data.get(key, []), where.key(key), key)


def _unique(names: list[str], where: Where) -> None:
    seen: set[str] = set()
    for i, n in enumerate(names):
        if n in seen:
            raise where.index(i).key("name").error("a unique name", n)
        seen.add(n)


def _load_kind(kind: str, name: str, where: Where) -> Any:
    try:
        return registry.load(kind, name)
    except RegistryError as exc:
        known = registry.names(kind)
        hint = suggest(name, known) or f"known: {', '.join(known)}"
        if name in known:  # registered but failed to import
            hint = str(exc)
        raise where.error(f"a known {kind} name", name, hint) from None


def _options(cls: Any, table: Any, where: Where) -> Any:
    options_cls = getattr(cls, "Options", None)
    if options_cls is None:
        if table:
            raise where.error("no options (this kind takes none)", table)
        return None
    return parse(options_cls, table if table is not None else {}, where)


def _named(model: Any, table: Any, where: Where, kind: str, kind_key: str) -> Any:
    if not isinstance(table, dict):
        raise where.error("a table", table)
    keys = ("name", kind_key, "options", *(("enabled",) if model is OutputConfig else ()))
    reject_unknown(table, keys, where)
    for key in ("name", kind_key):
        if not isinstance(table.get(key), str) or not table[key]:
            raise where.key(key).error("a non-empty string", table.get(key, "nothing"))
    cls = _load_kind(kind, table[kind_key], where.key(kind_key))
    options = _options(cls, table.get("options", {}), where.key("options"))
    extra = {"enabled": table["enabled"]} if "enabled" in table else {}
    return model(table["name"], table[kind_key], options, **extra)


def _device(table: Any, where: Where) -> DeviceConfig:
    if not isinstance(table, dict):
        raise where.error("a table", table)
    reject_unknown(table, DEVICE_KEYS, where)
    for key in ("name", "driver"):
        if not isinstance(table.get(key), str) or not table[key]:
            raise where.key(key).error("a non-empty string", table.get(key, "nothing"))
    if "/" in table["name"]:
        raise where.key("name").error("a name without '/'", table["name"])
    cls = _load_kind("driver", table["driver"], where.key("driver"))
    options = _options(cls, table.get("options", {}), where.key("options"))
    rest = {k: v for k, v in table.items() if k not in ("name", "driver", "options")}
    for key in ("stale_after_s", "read_timeout_s", "backoff_max_s"):
        if key in rest:
            rest[key] = convert(float, rest[key], where.key(key))
            if not rest[key] > 0:
                raise where.key(key).error("a positive number of seconds", rest[key])
    if "enabled" in rest and not isinstance(rest["enabled"], bool):
        raise where.key("enabled").error("true or false", rest["enabled"])
    return DeviceConfig(table["name"], table["driver"], options, **rest)


def _check_bindings(
    bindings: tuple[BindingConfig, ...],
    skeleton: Skeleton,
    devices: tuple[DeviceConfig, ...],
    sections: dict[str, Any],
    where: Where,
) -> None:
    device_names = [d.name for d in devices]
    # sections add targets of their own (ik.<goal>.x, deform.<name>.amount)
    targets = list(skeleton.dof_names)
    for section in sections.values():
        if isinstance(section, TargetSection):
            targets += section.target_names()
    for i, b in enumerate(bindings):
        w = where.index(i)
        if b.target not in targets:
            raise w.key("target").error(
                "a joint degree of freedom, IK target coordinate or section target",
                b.target,
                suggest(b.target, targets),
            )
        for k, src in enumerate(b.sources):
            device = src.channel.split("/", 1)[0]
            if "/" not in src.channel or device not in device_names:
                key = w.key("channel") if b.channel else w.key("inputs").index(k).key("channel")
                hint = (
                    suggest(device, device_names) or f"devices: {', '.join(device_names) or 'none'}"
                )
                raise key.error(
                    "a channel '<device>/<name>' of a configured device", src.channel, hint
                )


def _check_watched(
    outputs: tuple[OutputConfig, ...], devices: tuple[DeviceConfig, ...], where: Where
) -> None:
    names = [d.name for d in devices]
    for i, o in enumerate(outputs):
        if not isinstance(o.options, WatchesDevices):
            continue
        for k, name in enumerate(o.options.watch_devices):
            if name not in names:
                hint = suggest(name, names) or f"devices: {', '.join(names) or 'none'}"
                raise (
                    where.index(i)
                    .key("options")
                    .key("watch_devices")
                    .index(k)
                    .error("the name of a configured device", name, hint)
                )


def offered_channels(device: DeviceConfig) -> tuple[str, ...]:
    """The channels a device's driver offers before it opens (none: known only once open).

    Drivers build their channel list in ``__init__`` without I/O when the
    options name the channels (signals, servos, DBC messages); others (HID)
    learn them from the device and return none here.
    """
    try:
        driver = registry.load("driver", device.driver)(device.name, device.options, MONOTONIC)
        return tuple(spec.id for spec in driver.channels())
    except ConfigError:
        raise
    except Exception:  # not knowable here: the run reports what is wrong with the device
        return ()


def _check_channels(
    bindings: tuple[BindingConfig, ...], devices: tuple[DeviceConfig, ...], where: Where
) -> None:
    """A binding's channel must be one its device offers, where the config alone says which."""
    offered: dict[str, tuple[str, ...]] = {}
    for i, b in enumerate(bindings):
        for k, src in enumerate(b.sources):
            name = src.channel.split("/", 1)[0]
            if name not in offered:
                offered[name] = offered_channels(next(d for d in devices if d.name == name))
            channels = offered[name]
            if channels and src.channel not in channels:
                key = where.index(i).key("channel")
                if not b.channel:
                    key = where.index(i).key("inputs").index(k).key("channel")
                shown = ", ".join(channels[:12]) + (", …" if len(channels) > 12 else "")
                hint = suggest(src.channel, channels) or f"{name} offers {shown}"
                raise key.error(f"a channel that device {name!r} offers", src.channel, hint)
