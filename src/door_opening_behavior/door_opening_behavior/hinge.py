"""Left- and right-hinged doors: the mirror between a door's own frame and the kinematics' one.

The kinematics, the planner, the course corrector and the estimator work in the frame of a
right-hinged door (kinematics.py: origin on the hinge axis, X along the shut door toward the
handle, Y toward the pull side). A door's own frame is always right-handed with Y toward the
pull side, so for a door hinged on the left (seen from the pull side) the handle lies on -X:
its world is the right-hinged one mirrored in X -> -X. In the door's own frame theta3, theta4,
gamma (all counter-clockwise seen from above, as the arm's joints measure them) and every turn
change sign; the opening theta1 does not.

Everything that crosses between the two frames (door-frame poses, base motions, joint angles,
turn rates, free-space polygons) goes through `HingeMirror`, whose maps are their own inverses,
so the same call converts either way. For a right hinge (and a drawer, which has no side) every
map is the identity.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from atrv_common.profiles import ObjectProfile
from door_opening_behavior.approach import Pose2D, wrap_angle
from door_opening_behavior.conversions import THETA3_JOINT, THETA4_JOINT
from door_opening_behavior.kinematics import RobotProfile

HINGE_SIDES = ('right', 'left')


@dataclass(frozen=True)
class HingeMirror:
    """Maps between an object's own door frame and the right-hinged frame of the kinematics."""

    left: bool = False

    @property
    def sign(self) -> float:
        """+1 for a right hinge, -1 for a left one: the factor on theta3, theta4 and gamma."""
        return -1.0 if self.left else 1.0

    def angle(self, angle_rad: float) -> float:
        """theta3, theta4, gamma, a platform heading phi, a turn rate or a curvature (floats or
        arrays; 0 stays +0)."""
        return 0.0 - angle_rad if self.left else angle_rad

    def pose(self, pose: Pose2D) -> Pose2D:
        """A pose in the door frame (e.g. base_link): x -> -x, heading reflected about Y."""
        if not self.left:
            return pose
        return Pose2D(-pose.x_m, pose.y_m, wrap_angle(math.pi - pose.yaw_rad))

    def motion(self, motion: Pose2D) -> Pose2D:
        """A motion in the base's own frame (forward x, left y): a mirrored base moves forward
        the same, sideways and turning the other way."""
        if not self.left:
            return motion
        return Pose2D(motion.x_m, -motion.y_m, wrap_angle(-motion.yaw_rad))

    def joints(self, joints: Mapping[str, float]) -> dict[str, float]:
        """Arm joint angles: the two vertical joints (theta4, theta3) change sign, the wrist
        pitch does not."""
        out = dict(joints)
        if self.left:
            for name in (THETA4_JOINT, THETA3_JOINT):
                if name in out:
                    out[name] = wrap_angle(-out[name])
        return out

    def robot(self, robot: RobotProfile) -> RobotProfile:
        """The robot as the mirrored world sees it: its arm mount on the other side of base_link
        (the footprint is symmetric)."""
        if not self.left:
            return robot
        return dataclasses.replace(robot, mount_y_m=-robot.mount_y_m)

    def polygon(self, points: np.ndarray | None) -> np.ndarray | None:
        """A free-space polygon (N, 2) in the door frame, vertex order kept counter-clockwise."""
        if points is None or not self.left:
            return points
        pts = np.array(points, dtype=float)
        pts[:, 0] = -pts[:, 0]
        return pts[::-1].copy()


RIGHT = HingeMirror(False)
LEFT = HingeMirror(True)


def hinge_side(profile: ObjectProfile) -> str:
    """The profile's `hinge_side`; ValueError for anything but right or left."""
    side = profile.hinge_side
    if side not in HINGE_SIDES:
        raise ValueError(f'{profile.name}.hinge_side must be one of {", ".join(HINGE_SIDES)}, '
                         f'got {side!r}')
    return str(side)


def hinge_mirror(profile: ObjectProfile) -> HingeMirror:
    """The mirror for this object: LEFT for a left-hinged door, else RIGHT (a drawer slides
    straight out, so its side changes nothing)."""
    side = hinge_side(profile)
    return LEFT if side == 'left' and profile.kind == 'door' else RIGHT
