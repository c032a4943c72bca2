"""The ``[retarget]`` config section: how clips from other skeletons map onto this rig.

```toml
[retarget]
source_preset = "auto"      # naming of the source skeleton: auto, mixamo, cmu, biovision, …
target_preset = "auto"      # of this rig: auto = the VRM humanoid map, else the best preset
keep_contacts = false       # pin feet/hands where the source's rest on the ground
clamp = true                # honour this rig's joint limits
face_forward = false        # turn clips to start facing this rig's forward
source_up = "auto"          # the clips' up axis: y, z, x, -y, -z, -x, or auto (from the rest pose)
target_up = "auto"          # this rig's up axis

[retarget.source]           # humanoid bone = joint of the source (over the preset)
Hips = "root"

[retarget.target]           # humanoid bone = joint of this rig (over the preset)
LeftUpperArm = "arm_l"
```

Bones are Unity ``HumanBodyBones`` names (``Hips``, ``LeftUpperArm`` …). The
target joints are checked against the rig here; the source joints when a clip
is retargeted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from puppet.config.schema import Where, parse, suggest
from puppet.humanoid import HUMAN_BONES
from puppet.take.bonemaps import BONE_PRESETS
from puppet.take.upaxis import UP_NAMES

PRESET_NAMES = ("auto", *BONE_PRESETS)


@dataclass(frozen=True)
class RetargetSection:
    source_preset: str = "auto"
    target_preset: str = "auto"
    keep_contacts: bool = False
    clamp: bool = True
    face_forward: bool = False
    source_up: str = "auto"
    target_up: str = "auto"
    source: dict[str, str] = field(default_factory=dict)
    target: dict[str, str] = field(default_factory=dict)


def check_bones(table: dict[str, str], where: Where, joints: Any = None) -> None:
    """Each key a humanoid bone; each value a joint of ``joints`` when given."""
    for bone, joint in table.items():
        if bone not in HUMAN_BONES:
            raise where.key(bone).error(
                "a humanoid bone (Unity HumanBodyBones name)",
                bone,
                suggest(bone, HUMAN_BONES) or "e.g. Hips, Spine, LeftUpperArm",
            )
        if joints is not None and joint not in joints:
            raise where.key(bone).error(
                "a joint of the rig", joint, suggest(joint, joints) or "see puppet rig show"
            )


def check_up(value: str, where: Where) -> None:
    """An up axis name (``[retarget] source_up``, ``--source-up`` …)."""
    if value not in UP_NAMES:
        hint = suggest(value, UP_NAMES) or "auto: read off the rest pose"
        raise where.error("an up axis, one of " + ", ".join(UP_NAMES), value, hint)


def parse_retarget_section(table: Any, where: Where, skeleton: Any) -> RetargetSection:
    section = parse(RetargetSection, table, where)
    for key in ("source_preset", "target_preset"):
        value = getattr(section, key)
        if value not in PRESET_NAMES:
            raise where.key(key).error(
                "one of " + ", ".join(PRESET_NAMES), value, suggest(value, PRESET_NAMES)
            )
    for key in ("source_up", "target_up"):
        check_up(getattr(section, key), where.key(key))
    check_bones(section.source, where.key("source"))
    check_bones(
        section.target,
        where.key("target"),
        skeleton.names if skeleton is not None else None,
    )
    return section
