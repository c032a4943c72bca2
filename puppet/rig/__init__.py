"""The rig: an immutable skeleton model and a mutable pose reused every tick."""

from puppet.rig.fk import ForwardKinematics
from puppet.rig.pose import Pose
from puppet.rig.skeleton import DofKind, JointKind, JointSpec, Skeleton

__all__ = ["DofKind", "ForwardKinematics", "JointKind", "JointSpec", "Pose", "Skeleton"]
