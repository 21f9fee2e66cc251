"""Pure helpers between ROS messages and the plain types of the core (no rclpy).

Reading works on any object with the message's attributes (so tests can pass stand-ins);
building imports the standard message classes, which are plain Python, not rclpy.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from door_opening_behavior.approach import Pose2D, wrap_angle
from door_opening_behavior.sequencer import OdomSample, TrialResult

# The paper's joint angles on the arm's URDF joints: theta4 is the PR 90 on the base, theta3
# the PW 70 main axis; both vertical, positive CCW seen from above, zero with the links in line
# (so the joint angles are the paper's angles; the door frame is a right-hinged door).
THETA4_JOINT = 'base_yaw_joint'
THETA3_JOINT = 'wrist_yaw_joint'
PITCH_JOINT = 'wrist_pitch_joint'


def paper_to_joints(theta3_rad: float, theta4_rad: float) -> dict[str, float]:
    return {THETA4_JOINT: wrap_angle(theta4_rad), THETA3_JOINT: wrap_angle(theta3_rad)}


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Heading about +Z of a quaternion (REP-103: yaw of a planar pose)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


# A stamp at most this much older than its arrival is the bridge's clock (the same machine's):
# odometry is then as old as its stamp. Otherwise (no stamp, another clock) it is as old as its
# arrival.
MAX_STAMP_LAG_S = 2.0


def odom_to_sample(msg: Any, received_s: float) -> OdomSample | None:
    """nav_msgs/Odometry -> OdomSample; None if any used field is not finite.

    Its time is the message's stamp when that is plausible: a sample that waited in a queue
    (this process starved on a loaded machine) is as old as what it says, not fresh."""
    stamp = msg.header.stamp
    stamp_s = stamp.sec + stamp.nanosec * 1e-9
    if 0.0 <= received_s - stamp_s <= MAX_STAMP_LAG_S:
        received_s = stamp_s
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    t = msg.twist.twist
    values = (p.x, p.y, q.x, q.y, q.z, q.w, t.linear.x, t.angular.z)
    if not all(math.isfinite(v) for v in values):
        return None
    if q.x == q.y == q.z == q.w == 0.0:
        return None
    return OdomSample(Pose2D(p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w)),
                      t.linear.x, t.angular.z, received_s)


def joint_state_to_dict(msg: Any) -> dict[str, float]:
    """sensor_msgs/JointState -> {name: position}; missing positions are NaN."""
    positions = list(msg.position)
    out = {}
    for i, name in enumerate(msg.name):
        out[name] = float(positions[i]) if i < len(positions) else math.nan
    return out


def twist(speed_mps: float, turn_rate_radps: float):
    from geometry_msgs.msg import Twist

    msg = Twist()
    msg.linear.x = float(speed_mps)
    msg.angular.z = float(turn_rate_radps)
    return msg


def joint_trajectory(positions_rad: Mapping[str, float], duration_s: float):
    """One-point trajectory: the arm driver ramps there within its own limits."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory()
    msg.joint_names = list(positions_rad)
    point = JointTrajectoryPoint()
    point.positions = [float(positions_rad[n]) for n in msg.joint_names]
    sec = int(duration_s)
    point.time_from_start.sec = sec
    point.time_from_start.nanosec = min(999_999_999, int(round((duration_s - sec) * 1e9)))
    msg.points = [point]
    return msg


def result_status(result: TrialResult):
    """TrialResult -> diagnostic_msgs/DiagnosticStatus (OK success, WARN failure, ERROR abort)."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    level = {'success': 0, 'failure': 1}.get(result.outcome, 2)
    msg = DiagnosticStatus(level=bytes([level]), name='door_opener/result',
                           hardware_id='door_opening',
                           message=f'{result.outcome}: {result.reason}')
    msg.values = [KeyValue(key=k, value=v) for k, v in result.key_values().items()]
    return msg


def status_level(msg: Any) -> int:
    """A DiagnosticStatus's level as an int (rclpy gives the byte field as bytes)."""
    level = msg.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def status_values(msg: Any) -> dict[str, str]:
    """DiagnosticStatus key-values as a dict (for tests and tools reading the result)."""
    return {kv.key: kv.value for kv in msg.values}


def marker_array(markers, stamp=None, frame_id: str = 'odom'):
    """scene.SceneMarker list -> visualization_msgs/MarkerArray; the first marker is a
    DELETEALL, so markers a previous scene had and this one lacks disappear."""
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker, MarkerArray

    kinds = {'cube': Marker.CUBE, 'cylinder': Marker.CYLINDER, 'line_strip': Marker.LINE_STRIP,
             'text': Marker.TEXT_VIEW_FACING}
    out = MarkerArray()
    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id = frame_id
    out.markers.append(clear)
    for m in markers:
        msg = Marker(ns=m.ns, id=int(m.marker_id), type=kinds[m.kind], action=Marker.ADD,
                     text=m.text, frame_locked=False)
        msg.header.frame_id = frame_id
        if stamp is not None:
            msg.header.stamp = stamp
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (
            float(m.x_m), float(m.y_m), float(m.z_m))
        msg.pose.orientation.z = math.sin(m.yaw_rad / 2)
        msg.pose.orientation.w = math.cos(m.yaw_rad / 2)
        msg.scale.x, msg.scale.y, msg.scale.z = (float(v) for v in m.scale)
        msg.color.r, msg.color.g, msg.color.b, msg.color.a = (float(v) for v in m.rgba)
        msg.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in m.points]
        out.markers.append(msg)
    return out
