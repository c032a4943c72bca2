"""Animation maths: curves, quaternions, velocity control, arc length, key reduction."""

from puppet.anim.arclength import ArcLength, ChordTable, PathMotion, SpeedProfile
from puppet.anim.curves import (
    Bezier,
    BezierSpline,
    BSpline,
    CatmullRom,
    Hermite,
    KochanekBartels,
    Linear,
    Step,
    auto_tangents,
    kochanek_bartels_tangents,
    uniform_knots,
)
from puppet.anim.quat import QuatCurve, slerp, squad
from puppet.anim.timewarp import TimeWarp, Warped, ease_in_out, sine_ease, smoothstep

__all__ = [
    "ArcLength",
    "BSpline",
    "Bezier",
    "BezierSpline",
    "CatmullRom",
    "ChordTable",
    "Hermite",
    "KochanekBartels",
    "Linear",
    "PathMotion",
    "QuatCurve",
    "SpeedProfile",
    "Step",
    "TimeWarp",
    "Warped",
    "auto_tangents",
    "ease_in_out",
    "kochanek_bartels_tangents",
    "sine_ease",
    "slerp",
    "smoothstep",
    "squad",
    "uniform_knots",
]
