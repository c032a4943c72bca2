"""``puppet take retarget CLIP --to RIG OUT.mcap`` and ``puppet play CLIP --retarget RIG``.

CLIP is a take (.mcap) or a BVH file; RIG a config (.toml) or a character
file (.glb, .gltf, .vrm). Bone maps: the rig config's ``[retarget]`` section,
a VRM's humanoid map, else the best-matching preset (:mod:`puppet.take.bonemaps`).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from puppet.errors import ConfigError

EPILOG = """example:
  puppet take retarget puppet/data/bvh/mocapbank-sample.bvh --to configs/demo.toml walk-demo.mcap
  puppet take retarget walk.mcap --to configs/characters/blockman.vrm --keep-contacts walk-bm.mcap
  puppet take retarget blender-walk.bvh --source-up z --to configs/demo.toml walk-demo.mcap"""


def add_parser(sub: Any, guard: Any, positive: Any) -> None:
    """``take retarget``; ``guard`` maps errors to exit codes, ``positive`` parses --scale."""
    ret = sub.add_parser(
        "retarget",
        help="apply a take or BVH clip to another rig (names, proportions, rest pose)",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ret.add_argument("clip", type=Path, help="a take (.mcap) or a BVH clip")
    ret.add_argument("out", type=Path, help="the retargeted take (.mcap)")
    ret.add_argument("--to", type=Path, required=True, metavar="RIG", help="config or character")
    add_options(ret, positive)
    ret.add_argument("--json", action="store_true", help="print the summary as JSON")
    ret.set_defaults(func=guard(cmd_retarget))


def add_options(p: Any, positive: Any) -> None:
    """Options shared with ``puppet play --retarget``."""
    from puppet.take.retarget_config import PRESET_NAMES
    from puppet.take.upaxis import UP_NAMES

    p.add_argument("--scale", type=positive, default=0.01, help="BVH: metres per unit (0.01: cm)")
    p.add_argument(
        "--keep-contacts",
        action="store_true",
        default=None,
        help="pin feet and hands where the source's rest on the ground (IK)",
    )
    p.add_argument("--source-preset", choices=PRESET_NAMES, default=None, help="source naming")
    p.add_argument("--target-preset", choices=PRESET_NAMES, default=None, help="rig naming")
    p.add_argument("--no-clamp", action="store_true", help="ignore the rig's joint limits")
    p.add_argument(
        "--face-forward",
        action="store_true",
        default=None,
        help="turn the clip to start facing the rig's forward (for rigs that cannot turn far)",
    )
    axes = ", ".join(UP_NAMES)
    p.add_argument(
        "--source-up",
        default=None,
        metavar="AXIS",
        help=f"the clip's up axis: {axes} (default: [retarget] source_up, else auto)",
    )
    p.add_argument(
        "--target-up",
        default=None,
        metavar="AXIS",
        help=f"the rig's up axis: {axes} (default: [retarget] target_up, else auto)",
    )


@dataclass
class Source:
    path: Path
    skeleton: Any
    times: np.ndarray
    q: np.ndarray
    humanoid: dict[str, str] = field(default_factory=dict)  # bone → joint (a VRM take)


@dataclass
class Target:
    path: Path
    config: Any
    header_config: str
    header_path: str


def read_source(path: Path, scale: float) -> Source:
    from puppet.take.reader import read_take

    if path.suffix.lower() == ".bvh":
        from puppet.io import bvh

        clip = bvh.read_bvh(path)
        if len(clip.frames) == 0:
            from puppet.errors import BvhError

            raise BvhError(f"{path}: no frames to retarget")
        skeleton, q, times = bvh.clip_to_rig(clip, scale)
        return Source(path, skeleton, times, q)
    take = read_take(path)
    if len(take.times) == 0:
        from puppet.errors import TakeError

        raise TakeError(f"{path}: no solved frames to retarget")
    humanoid: dict[str, str] = {}
    from puppet.character.export import character_of_take

    character = character_of_take(take.header)
    if character is not None:
        from puppet.take.bonemaps import from_vrm

        humanoid = from_vrm(character.humanoid, character.format.removeprefix("vrm"))
    return Source(path, take.skeleton(), take.times, take.q, humanoid)


def read_target(path: Path) -> Target:
    from puppet.character import CHARACTER_SUFFIXES
    from puppet.config import load
    from puppet.config.loader import from_dict

    if path.suffix.lower() in CHARACTER_SUFFIXES:
        if not path.is_file():
            raise ConfigError(str(path), "", "a character file", "no such file")
        text = f"[rig]\nfile = {json.dumps(str(path.resolve()))}\n"
        source = path.resolve().with_suffix(".retarget.toml")
        config = from_dict({"rig": {"file": str(path.resolve())}}, source)
        return Target(path, config, text, str(source))
    config = load(path)
    return Target(path, config, path.read_text(encoding="utf-8"), str(path.resolve()))


def bone_maps(
    source: Source, target: Target, args: argparse.Namespace
) -> tuple[dict[str, str], dict[str, str], Any]:
    """(source map, target map, the [retarget] section) — bad maps are one-line ConfigErrors."""
    from puppet.character import humanoid_map
    from puppet.take.bonemaps import BONE_PRESETS, detect_preset, from_vrm, preset_map
    from puppet.take.retarget_config import RetargetSection

    section = target.config.sections.get("retarget") or RetargetSection()
    where = f"{target.path}"
    s_preset = args.source_preset or section.source_preset
    t_preset = args.target_preset or section.target_preset
    src_names = source.skeleton.names
    if s_preset != "auto":
        s_map = preset_map(src_names, s_preset)
    else:
        s_map = dict(source.humanoid) or detect_preset(src_names)[1]
    for bone, joint in section.source.items():
        if joint not in source.skeleton.index:
            from puppet.config.schema import suggest

            raise ConfigError(
                where, f"retarget.source.{bone}", f"a joint of {source.path.name}", joint,
                suggest(joint, src_names) or f"it has {', '.join(src_names[:6])} …",
            )  # fmt: skip
    s_map.update(section.source)
    skeleton = target.config.skeleton()
    if t_preset != "auto":
        t_map = preset_map(skeleton.names, t_preset)
    else:
        vrm = humanoid_map(target.config)
        character = target.config.sections.get("character")
        version = getattr(character, "format", "vrm1").removeprefix("vrm")
        t_map = from_vrm(vrm, version) if vrm else detect_preset(skeleton.names)[1]
    t_map.update(section.target)
    if not t_map:
        raise ConfigError(
            where, "retarget.target", "a humanoid bone map for the rig",
            hint=f"it is not a VRM and its joints match no preset ({', '.join(BONE_PRESETS)}): "
            "add a [retarget.target] table, e.g. Hips = \"pelvis\"",
        )  # fmt: skip
    if not s_map:
        raise ConfigError(
            str(source.path), "", "a skeleton with humanoid bones",
            hint=f"its joints match no preset ({', '.join(BONE_PRESETS)}): add a "
            f"[retarget.source] table to {target.path.name}",
        )  # fmt: skip
    return s_map, t_map, section


@dataclass
class Retargeted:
    skeleton: Any
    times: np.ndarray
    q: np.ndarray
    summary: dict[str, Any]


def retarget(source: Source, target: Target, args: argparse.Namespace) -> Retargeted:
    from puppet.take.retarget import Retargeter, RetargetError
    from puppet.take.upaxis import axis_name

    s_map, t_map, section = bone_maps(source, target, args)
    skeleton = target.config.skeleton()
    clamp = section.clamp and not args.no_clamp
    face = args.face_forward if args.face_forward is not None else section.face_forward
    ups = {side: up_axis(args, section, side) for side in ("source", "target")}
    try:
        r = Retargeter(
            source.skeleton, skeleton, s_map, t_map, clamp=clamp, face_forward=face,
            source_up=ups["source"], target_up=ups["target"],
        )  # fmt: skip
    except RetargetError as exc:
        raise ConfigError(str(target.path), "retarget", "bone maps that pair the skeletons",
                          hint=str(exc)) from None  # fmt: skip
    result = r.run(source.q)
    keep = args.keep_contacts if args.keep_contacts is not None else section.keep_contacts
    summary: dict[str, Any] = {
        "source": str(source.path),
        "target": str(target.path),
        "frames": len(source.q),
        "bones": [p.bone for p in r.pairs],
        "height_ratio": round(r.height_ratio, 6),
        "source_up": axis_name(r.source_up),
        "target_up": axis_name(r.target_up),
        "clamped_samples": result.clamped,
        "notes": result.notes,
    }
    q = result.q
    if keep:
        from puppet.take.retarget_contacts import keep_contacts

        q, contacts = keep_contacts(r, result, source.q, source.times)
        summary["contacts"] = contacts
    return Retargeted(skeleton, source.times, q, summary)


def up_axis(args: argparse.Namespace, section: Any, side: str) -> str:
    """One side's up axis name: the flag, else the ``[retarget]`` key; checked (one line)."""
    from puppet.config.schema import Where
    from puppet.take.retarget_config import check_up

    flag = getattr(args, f"{side}_up", None)
    if flag is not None:
        check_up(flag, Where("command line", f"--{side}-up"))
        return str(flag)
    return str(getattr(section, f"{side}_up"))


def cmd_retarget(args: argparse.Namespace) -> int:
    from puppet.take.convert import write_solved_take

    if args.out.suffix.lower() != ".mcap":
        raise ConfigError(str(args.out), "", "an .mcap file (the retargeted take)", args.out.suffix)
    source = read_source(args.clip, args.scale)
    target = read_target(args.to)
    done = retarget(source, target, args)
    base = {"config": target.header_config, "config_path": target.header_path}
    write_solved_take(
        args.out, done.skeleton, done.times, done.q, name=args.out.stem,
        extra={"retarget": done.summary}, base_header=base,
    )  # fmt: skip
    s = done.summary
    if args.json:
        print(json.dumps(s))
        return 0
    print(
        f"retargeted {s['frames']} frames of {source.path.name} onto {target.path.name} → "
        f"{args.out} ({len(s['bones'])} bones, hip height ratio {s['height_ratio']:.3f})"
    )
    if s["source_up"] != s["target_up"]:
        print(f"  up axes: the clip's {s['source_up']} onto the rig's {s['target_up']}")
    if s["clamped_samples"]:
        print(f"  joint limits held {s['clamped_samples']} dof samples")
    for note in s["notes"]:
        print(f"  {note}")
    if "contacts" in s:
        c = s["contacts"]
        print(f"  contacts kept: {c['spans']} spans on {', '.join(c['effectors']) or 'none'}")
    return 0


def retargeted_take(path: Path, target_path: Path, args: argparse.Namespace) -> tuple[Any, Any]:
    """(take in memory, the target's config) for ``puppet play --retarget``."""
    from puppet.take.reader import RawSamples, Take
    from puppet.take.rigdata import skeleton_to_dict

    source = read_source(path, args.scale)
    target = read_target(target_path)
    done = retarget(source, target, args)
    header = {
        "name": path.stem,
        "rig": skeleton_to_dict(done.skeleton),
        "dofs": list(done.skeleton.dof_names),
        "targets": [],
        "config": target.header_config,
        "config_path": target.header_path,
        "extra": {"retarget": done.summary},
    }
    empty = np.zeros(0)
    raw = RawSamples([], np.zeros(0, dtype=np.intp), empty, empty, empty, [])
    take = Take(path, header, done.times, done.q, empty, np.zeros((0, 0)), raw)
    return take, target.config
