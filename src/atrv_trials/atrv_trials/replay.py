"""A replay copy of a trial bag for a 3D viewer (Foxglove, RViz): the bag with /tf and
/tf_static added, computed as robot_state_publisher and the base bridge's transform would have
broadcast them (ROS-free; mcap + mcap-ros2-support).

- odom -> base_link from every /odom message;
- the arm's links from the URDF (the bag's /robot_description, else the installed description)
  at the arm's joint angles: the simulator's ground truth when the bag has it, else
  /joint_states. The driver reports NaN for a joint whose clutch is open (its encoder is on the
  motor side), so on a robot's bag a free joint holds its last reading;
- the fixed joints once on /tf_static (transient local, as a latched publisher offers it).

tf2_msgs has no Python package here, so TFMessage's one-line definition is written into a
private prefix that the project's MCAP writer searches before the installed ones; its fields
are geometry_msgs', which are installed. The same reading of a bag (`read_motion`) feeds the
top-down replay picture (replay_picture.py).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.reader import make_reader
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory

from atrv_description.chain import UrdfJoint, joint_transform, urdf_joints
from atrv_recorder.mcap_writer import (
    INFINITE_NS,
    MessageDefinitionError,
    QosProfile,
    TrialWriter,
    ament_prefixes,
    read_metadata,
    ros2msg_schema,
)
from atrv_trials.analysis import ARM_JOINTS, _open_readable

TF_TYPE = 'tf2_msgs/msg/TFMessage'
# tf2_msgs/msg/TFMessage.msg (ROS 2 Jazzy), verbatim
TF_MESSAGE_DEFINITION = 'geometry_msgs/TransformStamped[] transforms\n'
STRING_TYPE = 'std_msgs/msg/String'
DESCRIPTION_TOPIC = '/robot_description'
SCENE_TOPIC = '/door_opening/scene'
ODOM_FRAME, BASE_FRAME = 'odom', 'base_link'
LATCHED = QosProfile(depth=1, durability='transient_local')
STREAM = QosProfile(depth=100)
MOTION_TOPICS = ('/odom', '/joint_states', '/sim/ground_truth', DESCRIPTION_TOPIC, SCENE_TOPIC)
# the arm's three URDF joints: the two free ones and the held wrist pitch
URDF_ARM_JOINTS = (*ARM_JOINTS, 'wrist_pitch_joint')


@dataclass(frozen=True)
class RecordedMarker:
    """A marker of a recorded scene, as the top-down picture needs it (odom, metres)."""

    ns: str
    kind: int                          # visualization_msgs/Marker type
    x_m: float
    y_m: float
    yaw_rad: float
    scale: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    points: tuple[tuple[float, float], ...]
    text: str


@dataclass
class BagMotion:
    """Where the robot was during a trial: log times (ns) and values."""

    start_ns: int
    odom: list[tuple[int, float, float, float]] = field(default_factory=list)  # x, y, yaw
    joints: list[tuple[int, dict[str, float]]] = field(default_factory=list)
    joint_source: str = ''
    urdf: str | None = None
    scene: list[tuple[int, list[RecordedMarker]]] = field(default_factory=list)


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _held(samples: list[tuple[int, dict[str, float]]]) -> list[tuple[int, dict[str, float]]]:
    """Joint samples with every NaN replaced by that joint's last finite value (dropped while
    it has none)."""
    last: dict[str, float] = {}
    out = []
    for t, values in samples:
        for name, v in values.items():
            if math.isfinite(v):
                last[name] = v
        if last:
            out.append((t, dict(last)))
    return out


def _marker(m) -> RecordedMarker:
    return RecordedMarker(m.ns, int(m.type), m.pose.position.x, m.pose.position.y,
                          _yaw(m.pose.orientation), (m.scale.x, m.scale.y, m.scale.z),
                          (m.color.r, m.color.g, m.color.b, m.color.a),
                          tuple((p.x, p.y) for p in m.points), m.text)


def read_motion(path: Path | str) -> BagMotion:
    """The base, arm, description and scene of a bag (a crashed bag is recovered first)."""
    readable, _complete, tmp = _open_readable(Path(path))
    try:
        return _read_motion(readable)
    finally:
        if tmp is not None:
            tmp.cleanup()


def _read_motion(path: Path) -> BagMotion:
    start_ns = int(read_metadata(path).get('trial', {}).get('start_time_ns', 0) or 0)
    truth: list[tuple[int, dict[str, float]]] = []
    measured: list[tuple[int, dict[str, float]]] = []
    motion = BagMotion(start_ns)
    first_ns = None
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, msg in reader.iter_decoded_messages(
                topics=list(MOTION_TOPICS)):
            t = message.log_time
            first_ns = t if first_ns is None else min(first_ns, t)
            topic = channel.topic
            if topic == '/odom':
                p = msg.pose.pose
                motion.odom.append((t, p.position.x, p.position.y, _yaw(p.orientation)))
            elif topic == DESCRIPTION_TOPIC:
                motion.urdf = msg.data
            elif topic == SCENE_TOPIC:
                motion.scene.append((t, [_marker(m) for m in msg.markers if m.action == 0]))
            else:
                values = {n: float(p) for n, p in zip(msg.name, msg.position)
                          if n in URDF_ARM_JOINTS}
                if values:
                    (truth if topic == '/sim/ground_truth' else measured).append((t, values))
    motion.start_ns = start_ns or first_ns or 0
    motion.joints, motion.joint_source = ((_held(truth), '/sim/ground_truth') if truth
                                          else (_held(measured), '/joint_states'))
    return motion


# ---- the replay copy ---------------------------------------------------------------------------
def _stamp(t_ns: int) -> dict[str, int]:
    return {'sec': t_ns // 1_000_000_000, 'nanosec': t_ns % 1_000_000_000}


def _transform(t_ns: int, parent: str, child: str, xyz, q) -> dict:
    return {'header': {'stamp': _stamp(t_ns), 'frame_id': parent}, 'child_frame_id': child,
            'transform': {'translation': dict(zip('xyz', map(float, xyz))),
                          'rotation': dict(zip('xyzw', map(float, q)))}}


def odom_transform(t_ns: int, x_m: float, y_m: float, yaw_rad: float) -> dict:
    """odom -> base_link as a geometry_msgs/TransformStamped (a dict the encoder takes)."""
    return _transform(t_ns, ODOM_FRAME, BASE_FRAME, (x_m, y_m, 0.0),
                      (0.0, 0.0, math.sin(yaw_rad / 2), math.cos(yaw_rad / 2)))


def joint_transforms(t_ns: int, joints: Iterable[UrdfJoint],
                     positions: dict[str, float]) -> list[dict]:
    """The movable joints' parent -> child transforms at these positions (robot_state_publisher's
    /tf); joints without a position are left out."""
    return [_transform(t_ns, j.parent, j.child, *joint_transform(j, positions[j.name]))
            for j in joints if j.kind != 'fixed' and j.name in positions]


def static_transforms(t_ns: int, joints: Iterable[UrdfJoint]) -> list[dict]:
    return [_transform(t_ns, j.parent, j.child, *joint_transform(j))
            for j in joints if j.kind == 'fixed']


def _duration_ns(value) -> int:
    if not isinstance(value, dict):
        return INFINITE_NS
    return min(INFINITE_NS, int(value.get('sec', 0)) * 1_000_000_000 + int(value.get('nsec', 0)))


def qos_from_metadata(text: str) -> list[QosProfile]:
    """A channel's `offered_qos_profiles` (rosbag2's YAML) back as QosProfile values."""
    items = yaml.safe_load(text or '') or []
    out = []
    for item in items if isinstance(items, list) else []:
        out.append(QosProfile(
            history=str(item.get('history', 'keep_last')), depth=int(item.get('depth', 10)),
            reliability=str(item.get('reliability', 'reliable')),
            durability=str(item.get('durability', 'volatile')),
            deadline_ns=_duration_ns(item.get('deadline')),
            lifespan_ns=_duration_ns(item.get('lifespan')),
            liveliness=str(item.get('liveliness', 'automatic')),
            liveliness_lease_duration_ns=_duration_ns(item.get('liveliness_lease_duration')),
            avoid_ros_namespace_conventions=bool(item.get('avoid_ros_namespace_conventions'))))
    return out


@dataclass(frozen=True)
class ReplayReport:
    path: Path
    tf_messages: int
    joint_source: str
    description_from: str


def write_replay(bag: Path | str, out_path: Path | str,
                 urdf: str | None = None) -> ReplayReport:
    """Copy `bag` to `out_path` with /tf and /tf_static added (and /robot_description, from
    `urdf` or the installed description, when the bag has none)."""
    bag, out_path = Path(bag), Path(out_path)
    readable, _complete, tmp = _open_readable(bag)
    try:
        motion = _read_motion(readable)
        description_from = DESCRIPTION_TOPIC
        if motion.urdf is None:
            if urdf is None:
                from atrv_description.urdf import robot_description
                urdf = robot_description()
            motion.urdf, description_from = urdf, 'the installed robot description'
        joints = urdf_joints(motion.urdf)
        with tempfile.TemporaryDirectory(prefix='door_trials-tf2-') as prefix:
            msg_dir = Path(prefix) / 'share' / 'tf2_msgs' / 'msg'
            msg_dir.mkdir(parents=True)
            (msg_dir / 'TFMessage.msg').write_text(TF_MESSAGE_DEFINITION)
            prefixes = [Path(prefix), *ament_prefixes()]
            encode_tf = serialize_dynamic(TF_TYPE, ros2msg_schema(TF_TYPE, prefixes))[TF_TYPE]
            with TrialWriter(out_path, prefixes=prefixes) as writer:
                tf_count = _copy_with_tf(readable, writer, motion, joints, encode_tf, prefixes,
                                         description_from != DESCRIPTION_TOPIC)
        return ReplayReport(out_path, tf_count, motion.joint_source, description_from)
    finally:
        if tmp is not None:
            tmp.cleanup()


def _copy_with_tf(source: Path, writer: TrialWriter, motion: BagMotion,
                  joints: list[UrdfJoint], encode_tf, prefixes, add_description: bool) -> int:
    with open(source, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, dict(record.metadata))
        channels = summary.channels if summary is not None else {}
        schemas = summary.schemas if summary is not None else {}
        for channel in channels.values():
            schema = schemas.get(channel.schema_id)
            if schema is None:
                continue
            try:
                writer.add_topic(channel.topic, schema.name, qos_from_metadata(
                    channel.metadata.get('offered_qos_profiles', '')))
            except MessageDefinitionError:
                continue      # a type not installed here: the copy goes without it
        first_ns = min([motion.start_ns] + [t for t, *_ in motion.odom[:1]])
        writer.add_topic('/tf_static', TF_TYPE, [LATCHED])
        writer.add_topic('/tf', TF_TYPE, [STREAM])
        writer.write('/tf_static', encode_tf({'transforms': static_transforms(first_ns, joints)}),
                     first_ns)
        if add_description:
            encode_string = serialize_dynamic(STRING_TYPE, ros2msg_schema(
                STRING_TYPE, prefixes))[STRING_TYPE]
            writer.add_topic(DESCRIPTION_TOPIC, STRING_TYPE, [LATCHED])
            writer.write(DESCRIPTION_TOPIC, encode_string({'data': motion.urdf}), first_ns)
        tf = [(t, [odom_transform(t, x, y, yaw)]) for t, x, y, yaw in motion.odom]
        tf += [(t, joint_transforms(t, joints, values)) for t, values in motion.joints]
        tf.sort(key=lambda item: item[0])
        pending = iter(tf)
        next_tf = next(pending, None)
        count = 0
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            while next_tf is not None and next_tf[0] <= message.log_time:
                writer.write('/tf', encode_tf({'transforms': next_tf[1]}), next_tf[0])
                count += 1
                next_tf = next(pending, None)
            if channel.topic in writer.channels:
                writer.write(channel.topic, message.data, message.log_time,
                             message.publish_time)
        while next_tf is not None:
            writer.write('/tf', encode_tf({'transforms': next_tf[1]}), next_tf[0])
            count += 1
            next_tf = next(pending, None)
    return count
