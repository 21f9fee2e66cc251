"""The replay copy (/tf, /tf_static, the description) and the top-down pictures, ROS-free, on a
synthetic trial bag written with TrialWriter: odometry, /joint_states with the free joints NaN
while the clutches are open (as the driver reports them), phases, the estimate and
door_opener's scene."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from mcap_ros2._dynamic import serialize_dynamic
from PIL import Image

from atrv_common.config_files import config_file
from atrv_common.profiles import load_objects
from atrv_description.urdf import robot_description
from atrv_recorder.mcap_writer import QosProfile, TrialWriter, ros2msg_schema
from atrv_testing.trial_bag_readers import read_with_rosbags
from atrv_trials import analysis, progress, replay, replay_picture
from atrv_trials.cli import main as door_trials
from door_opening_behavior import scene
from door_opening_behavior.approach import Pose2D
from door_opening_behavior.conversions import marker_array

T0 = 10**18
DOOR = Pose2D(1.0, -1.5, 0.0)
HUMAN = load_objects(config_file('doors.yaml'))['human']
LATCHED = QosProfile(depth=1, durability='transient_local')
TYPES = {'/odom': 'nav_msgs/msg/Odometry', '/joint_states': 'sensor_msgs/msg/JointState',
         '/door_opening/phase': 'std_msgs/msg/String',
         '/door_opening/door_angle': 'std_msgs/msg/Float64',
         '/door_opening/scene': 'visualization_msgs/msg/MarkerArray',
         '/robot_description': 'std_msgs/msg/String'}
PHASES = {0: 'grasp', 5: 'disengage', 10: 'drive_away', 30: 'release', 38: 'done'}
THETA4, THETA3 = 0.4, 0.2


def _encoders() -> dict:
    return {t: serialize_dynamic(t, ros2msg_schema(t))[t] for t in set(TYPES.values())}


def base_at(i: int) -> tuple[float, float, float]:
    """The base drives 0.6 m along +x (heading 0.3 rad) during drive_away (samples 10-30)."""
    s = 0.03 * (min(max(i, 10), 30) - 10)
    return 0.2 + s * math.cos(0.3), -0.4 + s * math.sin(0.3), 0.3


def write_trial(path: Path, *, description: bool = True) -> Path:
    enc = _encoders()
    w = TrialWriter(path, chunk_size_bytes=4096, flush_interval_s=0.0)
    for topic, type_name in TYPES.items():
        if topic != '/robot_description' or description:
            w.add_topic(topic, type_name, [LATCHED] if topic in (
                '/robot_description', '/door_opening/scene', '/door_opening/phase') else [])
    w.add_metadata('trial', {'start_time_ns': T0})
    if description:
        w.write('/robot_description', enc[TYPES['/robot_description']](
            {'data': robot_description()}), T0)
    for i in range(40):        # 10 Hz, 4 s
        t = T0 + i * 100_000_000 + 1
        if i in PHASES:
            w.write('/door_opening/phase', enc[TYPES['/door_opening/phase']](
                {'data': PHASES[i]}), t)
        x, y, yaw = base_at(i)
        w.write('/odom', enc[TYPES['/odom']]({
            'header': {'frame_id': 'odom'}, 'child_frame_id': 'base_link',
            'pose': {'pose': {'position': {'x': x, 'y': y},
                              'orientation': {'z': math.sin(yaw / 2), 'w': math.cos(yaw / 2)}}}}),
            t)
        free = 5 <= i < 34          # the pins are out from disengage to reengage
        w.write('/joint_states', enc[TYPES['/joint_states']]({
            'name': ['base_yaw_joint', 'wrist_yaw_joint', 'wrist_pitch_joint'],
            'position': [math.nan if free else THETA4 + 0.01 * (i >= 34),
                         math.nan if free else THETA3, 0.05]}), t + 1)
        opening = math.radians(3.0) * (min(max(i, 10), 30) - 10) if i >= 10 else None
        if opening is not None:
            w.write('/door_opening/door_angle', enc[TYPES['/door_opening/door_angle']](
                {'data': opening}), t + 2)
        if i in (0, 10, 20, 30):
            markers = scene.scene_markers(HUMAN, DOOR, opening=opening,
                                          drive_path=(Pose2D(0.2, -0.4, 0.3),
                                                      Pose2D(0.8, -0.2, 0.3)),
                                          predicted_opening=1.2,
                                          reached_opening=opening)
            w.write('/door_opening/scene', enc[TYPES['/door_opening/scene']](
                marker_array(markers)), t + 3)
    w.add_metadata('outcome', {'outcome': 'success', 'object': 'human',
                               'theta3_0_rad': THETA3, 'gamma_rad': THETA3 + THETA4})
    w.close()
    return path


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> Path:
    return write_trial(tmp_path_factory.mktemp('bags') / 'trial.mcap')


def _transforms(messages) -> list:
    return [(t, tf) for t, msg in messages for tf in msg.transforms]


def test_the_replay_copy_decodes_with_rosbags_and_holds_the_transforms(bag, tmp_path):
    report = replay.write_replay(bag, tmp_path / 'replay.mcap')
    assert report.joint_source == '/joint_states'
    assert report.description_from == '/robot_description'
    original, copy = read_with_rosbags(bag), read_with_rosbags(report.path)
    assert set(copy) == set(original) | {'/tf', '/tf_static'}
    for topic, entry in original.items():
        assert copy[topic]['type'] == entry['type'], topic
        assert len(copy[topic]['messages']) == len(entry['messages']), topic
    assert copy['/tf']['type'] == copy['/tf_static']['type'] == 'tf2_msgs/msg/TFMessage'
    assert copy['/tf_static']['qos'][0].durability.name == 'TRANSIENT_LOCAL'

    static = {(tf.header.frame_id, tf.child_frame_id): tf
              for _, tf in _transforms(copy['/tf_static']['messages'])}
    assert set(static) == {('base_link', 'arm_mount_link'), ('hand_link', 'magnet_link')}
    assert static[('hand_link', 'magnet_link')].transform.translation.x == pytest.approx(-0.127)

    moving = _transforms(copy['/tf']['messages'])
    odom = [(t, tf) for t, tf in moving if tf.child_frame_id == 'base_link']
    assert len(odom) == 40
    for i, (t, tf) in enumerate(odom):
        x, y, yaw = base_at(i)
        assert tf.header.frame_id == 'odom'
        assert (tf.transform.translation.x, tf.transform.translation.y) == pytest.approx((x, y))
        assert 2 * math.atan2(tf.transform.rotation.z, tf.transform.rotation.w) == \
            pytest.approx(yaw)
        assert tf.header.stamp.sec * 10**9 + tf.header.stamp.nanosec == t
    # theta4: arm_mount_link -> arm_link about -z; while the clutch is open (NaN) the last
    # reading holds, and the reading after it counts again
    arm = [tf for _, tf in moving if tf.child_frame_id == 'arm_link']
    assert len(arm) == 40
    angles = [-2 * math.atan2(tf.transform.rotation.z, tf.transform.rotation.w) for tf in arm]
    assert angles[:34] == pytest.approx([THETA4] * 34)
    assert angles[34:] == pytest.approx([THETA4 + 0.01] * 6)
    assert {tf.child_frame_id for _, tf in moving} == {'base_link', 'arm_link', 'wrist_link',
                                                      'hand_link'}
    scenes = copy['/door_opening/scene']['messages']
    assert [m.ns for m in scenes[-1][1].markers[1:]][:1] == [scene.HINGE]


def test_a_bag_without_a_description_gets_the_installed_one(tmp_path):
    bag = write_trial(tmp_path / 'no_urdf.mcap', description=False)
    report = replay.write_replay(bag, tmp_path / 'replay.mcap')
    assert report.description_from == 'the installed robot description'
    copy = read_with_rosbags(report.path)
    assert copy['/robot_description']['messages'][0][1].data == robot_description()
    assert copy['/robot_description']['qos'][0].durability.name == 'TRANSIENT_LOCAL'


def test_the_view_places_the_door_from_the_recorded_scene(bag):
    view = replay_picture.trial_view(bag)
    assert view.door_in_odom.distance_to(DOOR) < 1e-9
    assert view.profile.name == 'human'
    assert view.footprint_m == pytest.approx((1.16, 0.81), abs=0.01)
    # the arm's magnet with the held theta4 / theta3 during the drive, base_link moved on
    t_drive = 2.05
    base = view.base_pose(t_drive)
    assert (base.x_m, base.y_m) == pytest.approx(base_at(20)[:2])
    magnet = view.arm_xy(t_drive)[-1]
    assert math.dist(magnet, (base.x_m, base.y_m)) > 0.5
    labels = [label for label, _ in view.key_times()]
    assert labels == ['grasp', 'peak opening', 'release'] or \
        labels == ['grasp', 'release', 'peak opening']


def test_analyze_writes_the_replay_gif_and_the_key_moments(bag, tmp_path, capsys):
    assert door_trials(['analyze', str(bag), '--out', str(tmp_path), '--replay']) == 0
    captured = capsys.readouterr()
    assert '[########################] 1/1 bags' in captured.err
    gif, png = tmp_path / 'trial_replay.gif', tmp_path / 'trial_key_moments.png'
    view = replay_picture.trial_view(bag)
    with Image.open(gif) as image:
        assert image.n_frames == len(replay_picture.frame_times(view)) >= 20
        assert image.size[0] >= 400 and image.size[1] >= 200
    with Image.open(png) as image:
        assert image.size[0] > 2 * image.size[1]        # three panels side by side
    assert (tmp_path / 'trial_replay.mcap').is_file()
    assert f'replay: {tmp_path / "trial_replay.mcap"}' in captured.out


def test_frames_are_dense_through_the_pull(bag):
    view = replay_picture.trial_view(bag)
    times = replay_picture.frame_times(view, max_frames=30)
    assert len(times) <= 30 and times == sorted(times)
    # drive_away at 1.0 s to the end of release at 3.8 s: half the frames
    assert len([t for t in times if 0.7 <= t <= 3.8]) >= 14
    times = replay_picture.frame_times(view, max_frames=80)
    pull = [t for t in times if 0.7 <= t <= 3.8]
    assert max(b - a for a, b in zip(pull, pull[1:])) <= replay_picture.MIN_FRAME_STEP_S + 1e-6


def test_the_sweep_sheet_has_a_panel_per_pose(bag, tmp_path):
    trial = analysis.load_trial(bag)
    entries = [trial, analysis.NotRun(0.0, 0.0, 'cannot be reached')]
    sheet = replay_picture.sweep_sheet(entries, tmp_path / 'sheet.png', title='sweep')
    with Image.open(sheet) as image:
        assert image.size[0] > 150 and image.size[1] > 150


def test_progress_counts_and_estimates_what_is_left():
    now = [100.0]
    p = progress.Progress(4, clock=lambda: now[0])
    assert p.line('pose') == 'pose 1 of 4, 0 s elapsed, time left unknown'
    now[0] += 30.0
    p.step()
    assert p.line('pose') == 'pose 2 of 4, 30 s elapsed, about 1 min 30 s left'
    p.step()
    assert p.bar(width=8) == '[####....] 2/4 bags, 30 s elapsed, about 30 s left'
    assert progress.duration_text(3725) == '1 h 02 min'
