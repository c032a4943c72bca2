"""Which joint of a skeleton is which humanoid bone: presets for the common rig conventions.

Retargeting pairs joints of two skeletons through the humanoid bones they
stand for (Unity ``HumanBodyBones`` names, :mod:`puppet.humanoid`). A rig
gets its map from, in order: an explicit table (``[retarget.source]`` /
``[retarget.target]``), a VRM character's humanoid map, or the preset whose
joint names it matches best (``mixamo``, ``cmu``, ``biovision``, ``daz``,
``puppet`` — the demo rig — and ``unity``, joints named like the bones).
Joint names match with any ``namespace:`` prefix dropped (``mixamorig:Hips``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from puppet.humanoid import HUMAN_BONES, PRESETS, unity_bone_name


def _sided(pairs: Iterable[tuple[str, str]], left: str, right: str) -> dict[str, str]:
    """``{"UpperArm": "{s}Arm"}`` for both sides: ``{s}`` is ``left`` / ``right``."""
    out: dict[str, str] = {}
    for bone, joint in pairs:
        out[f"Left{bone}"] = joint.format(s=left)
        out[f"Right{bone}"] = joint.format(s=right)
    return out


_FINGERS = (("Thumb", "Thumb"), ("Index", "Index"), ("Middle", "Middle"), ("Ring", "Ring"),
            ("Little", "Pinky"))  # fmt: skip
_PHALANX = ("Proximal", "Intermediate", "Distal")

BONE_PRESETS: dict[str, dict[str, str]] = {
    # Mixamo (FBX and its BVH exports, usually prefixed "mixamorig:")
    "mixamo": {
        "Hips": "Hips", "Spine": "Spine", "Chest": "Spine1", "UpperChest": "Spine2",
        "Neck": "Neck", "Head": "Head",
        **_sided(
            [("Shoulder", "{s}Shoulder"), ("UpperArm", "{s}Arm"), ("LowerArm", "{s}ForeArm"),
             ("Hand", "{s}Hand"), ("UpperLeg", "{s}UpLeg"), ("LowerLeg", "{s}Leg"),
             ("Foot", "{s}Foot"), ("Toes", "{s}ToeBase"), ("Eye", "{s}Eye")]
            + [(f"{f}{p}", f"{{s}}Hand{m}{i + 1}") for f, m in _FINGERS
               for i, p in enumerate(_PHALANX)],
            "Left", "Right",
        ),
    },
    # The CMU motion-capture library as converted to BVH (cgspeed / B. Hahne)
    "cmu": {
        "Hips": "Hips", "Spine": "LowerBack", "Chest": "Spine", "UpperChest": "Spine1",
        "Neck": "Neck", "Head": "Head",
        **_sided(
            [("Shoulder", "{s}Shoulder"), ("UpperArm", "{s}Arm"), ("LowerArm", "{s}ForeArm"),
             ("Hand", "{s}Hand"), ("UpperLeg", "{s}UpLeg"), ("LowerLeg", "{s}Leg"),
             ("Foot", "{s}Foot"), ("Toes", "{s}ToeBase"), ("IndexProximal", "{s}HandIndex1")],
            "Left", "Right",
        ),
        "LeftThumbProximal": "LThumb", "RightThumbProximal": "RThumb",
    },
    # The classic Biovision names (Hips, Chest, LeftCollar, LeftShoulder = upper arm …)
    "biovision": {
        "Hips": "Hips", "Spine": "Chest", "Chest": "Chest2", "UpperChest": "Chest3",
        "Neck": "Neck", "Head": "Head",
        **_sided(
            [("Shoulder", "{s}Collar"), ("UpperArm", "{s}Shoulder"), ("LowerArm", "{s}Elbow"),
             ("Hand", "{s}Wrist"), ("UpperLeg", "{s}Hip"), ("LowerLeg", "{s}Knee"),
             ("Foot", "{s}Ankle"), ("Toes", "{s}Toe")],
            "Left", "Right",
        ),
    },
    # DAZ / Poser figures (and the CMU library's Poser-style BVH release)
    "daz": {
        "Hips": "hip", "Spine": "abdomen", "Chest": "chest", "Neck": "neck", "Head": "head",
        **_sided(
            [("Shoulder", "{s}Collar"), ("UpperArm", "{s}Shldr"), ("LowerArm", "{s}ForeArm"),
             ("Hand", "{s}Hand"), ("UpperLeg", "{s}Thigh"), ("LowerLeg", "{s}Shin"),
             ("Foot", "{s}Foot"), ("Toes", "{s}Toe")],
            "l", "r",
        ),
    },
    "puppet": dict(PRESETS["puppet"]),  # configs/demo.toml and rigs named like it
    "unity": {b: b for b in HUMAN_BONES},  # joints named like the bones (a Unity export)
}  # fmt: skip


def bare(name: str) -> str:
    """A joint name without its ``namespace:`` prefix (``mixamorig:Hips`` → ``Hips``)."""
    return name.rsplit(":", 1)[-1]


def preset_map(joint_names: Iterable[str], preset: str) -> dict[str, str]:
    """Humanoid bone → joint for the preset's bones the rig has (prefixes ignored)."""
    by_bare: dict[str, str] = {}
    for name in joint_names:
        by_bare.setdefault(bare(name), name)
    table = BONE_PRESETS[preset]
    return {bone: by_bare[j] for bone, j in table.items() if j in by_bare}


def detect_preset(joint_names: Iterable[str]) -> tuple[str, dict[str, str]]:
    """The preset matching most joints (``("", {})`` when none matches two)."""
    names = list(joint_names)
    best: tuple[str, dict[str, str]] = ("", {})
    for preset in BONE_PRESETS:
        found = preset_map(names, preset)
        if len(found) > len(best[1]):
            best = (preset, found)
    return best if len(best[1]) >= 2 else ("", {})


def from_vrm(humanoid: Mapping[str, str], version: str = "1") -> dict[str, str]:
    """A VRM humanoid map (``leftUpperArm`` → joint) as Unity bone → joint."""
    out: dict[str, str] = {}
    for role, joint in humanoid.items():
        bone = unity_bone_name(role, version)
        if bone is not None:
            out[bone] = joint
    return out
