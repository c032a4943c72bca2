"""Inverse kinematics and constraints for live puppeteering.

``build_ik(section, skeleton)`` turns the rig's validated ``[ik]`` section into
the pipeline's IK stage: ``.coordinates`` (names bindings may target, such as
``ik.hand_l.x``), ``.values`` (written by the mapping every tick) and
``.solve(pose, dt) -> IkReport``. The solvers are usable on their own:
:func:`solve_two_bone`, :class:`Fabrik`, :class:`CcdChain`, :class:`DlsSolver`.
"""

from __future__ import annotations

from puppet.ik.ccd import CcdChain
from puppet.ik.config import IkSection, parse_ik_section
from puppet.ik.constraints import LookAt, Orient, Parent
from puppet.ik.dls import DlsGoal, DlsSolver, Objectives
from puppet.ik.fabrik import Fabrik, FabrikChain
from puppet.ik.kin import RigKinematics
from puppet.ik.stage import ChainReport, IkReport, IkStage
from puppet.ik.two_bone import TwoBoneChain, soft_reach, solve_two_bone
from puppet.rig.skeleton import Skeleton


def build_ik(section: IkSection | None, skeleton: Skeleton) -> IkStage:
    """The IK stage for ``section`` (``None``: no ``[ik]`` in the file, a stage that does nothing)."""
    return IkStage(section if section is not None else IkSection(), skeleton)


__all__ = [
    "CcdChain",
    "ChainReport",
    "DlsGoal",
    "DlsSolver",
    "Fabrik",
    "FabrikChain",
    "IkReport",
    "IkSection",
    "IkStage",
    "LookAt",
    "Objectives",
    "Orient",
    "Parent",
    "RigKinematics",
    "TwoBoneChain",
    "build_ik",
    "parse_ik_section",
    "soft_reach",
    "solve_two_bone",
]
