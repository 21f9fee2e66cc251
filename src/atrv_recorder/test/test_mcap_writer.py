"""TrialWriter: write real CDR, read it back with rosbags and mcap-ros2-support (ROS-free).

CDR payloads come from rosbags' own Jazzy typestore, so neither the bytes nor the reader's
type definitions come from our code; the readers decode only with the schemas we wrote.
"""

from __future__ import annotations

import ast
import multiprocessing
import os
import shutil
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.typesys import Stores, get_typestore

from atrv_common.waiting import wait_until
from atrv_recorder import mcap_writer
from atrv_recorder.mcap_writer import (
    CLOSED_METADATA,
    McapTrialError,
    MessageDefinitionError,
    QosProfile,
    TrialWriter,
    closed_cleanly,
    field_types,
    is_complete,
    read_metadata,
    recover,
    ros2msg_schema,
)
from atrv_testing.trial_bag_readers import read_with_mcap_ros2, read_with_rosbags

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
LATCHED = QosProfile(depth=1, durability='transient_local')


def header(i: int):
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=i, nanosec=7),
                                    frame_id='base_link')


def vec(x, y, z):
    return T['geometry_msgs/msg/Vector3'](x=x, y=y, z=z)


def sample(i: int) -> dict[str, tuple[str, object]]:
    """One message per recorded topic type, with values that depend on i."""
    kv = T['diagnostic_msgs/msg/KeyValue']
    status = T['diagnostic_msgs/msg/DiagnosticStatus'](
        level=1, name='door_opener', message='ok', hardware_id='sim',
        values=[kv(key='outcome', value='success'), kv(key='i', value=str(i))])
    pose = T['geometry_msgs/msg/Pose'](
        position=T['geometry_msgs/msg/Point'](x=float(i), y=2.0, z=0.0),
        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
    twist = T['geometry_msgs/msg/Twist'](linear=vec(0.1 * i, 0.0, 0.0), angular=vec(0, 0, 0.2))
    return {
        '/joint_states': ('sensor_msgs/msg/JointState', T['sensor_msgs/msg/JointState'](
            header=header(i), name=['base_yaw_joint', 'wrist_yaw_joint'],
            position=np.array([0.01 * i, np.nan]), velocity=np.array([0.0, 0.0]),
            effort=np.array([], dtype=np.float64))),
        '/odom': ('nav_msgs/msg/Odometry', T['nav_msgs/msg/Odometry'](
            header=header(i), child_frame_id='base_link',
            pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose,
                                                           covariance=np.zeros(36)),
            twist=T['geometry_msgs/msg/TwistWithCovariance'](twist=twist,
                                                             covariance=np.zeros(36)))),
        '/cmd_vel': ('geometry_msgs/msg/Twist', twist),
        '/door_opening/phase': ('std_msgs/msg/String', T['std_msgs/msg/String'](data=f'p{i}')),
        '/door_opening/door_angle': ('std_msgs/msg/Float64',
                                     T['std_msgs/msg/Float64'](data=0.01 * i)),
        '/arm/clutch/engaged': ('std_msgs/msg/Bool', T['std_msgs/msg/Bool'](data=i % 2 == 0)),
        '/door_opening/result': ('diagnostic_msgs/msg/DiagnosticStatus', status),
        '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray',
                         T['diagnostic_msgs/msg/DiagnosticArray'](header=header(i),
                                                                  status=[status, status])),
    }


def write_trial(path: Path, n: int, **kwargs) -> TrialWriter:
    writer = TrialWriter(path, **kwargs)
    for topic, (msg_type, _msg) in sample(0).items():
        qos = [LATCHED] if topic in ('/door_opening/phase', '/door_opening/result',
                                     '/arm/clutch/engaged') else [QosProfile()]
        writer.add_topic(topic, msg_type, qos)
    writer.add_metadata('trial', {'door': 'human', 'theta3_0_rad': 0.5236, 'gamma_rad': 0.0})
    for i in range(n):
        for topic, (msg_type, msg) in sample(i).items():
            t_ns = 1_000_000_000 + i * 10_000_000
            writer.write(topic, bytes(TS.serialize_cdr(msg, msg_type)), t_ns)
    return writer


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_every_topic_decodes_with_both_readers(tmp_path, compression):
    path = tmp_path / 'trial.mcap'
    writer = write_trial(path, 50, compression=compression, chunk_size_bytes=4096)
    writer.add_metadata('outcome', {'outcome': 'success', 'max_opening_rad': '1.2'})
    writer.close()
    assert is_complete(path)

    by_rosbags = read_with_rosbags(path)
    by_mcap, metadata, profile = read_with_mcap_ros2(path)
    assert profile == 'ros2'
    expected_types = {topic: t for topic, (t, _) in sample(0).items()}
    assert {k: v['type'] for k, v in by_rosbags.items()} == expected_types
    assert {k: v['type'] for k, v in by_mcap.items()} == expected_types
    assert {v['encoding'] for v in by_mcap.values()} == {'ros2msg'}
    for topic in expected_types:
        assert len(by_rosbags[topic]['messages']) == 50, topic
        assert len(by_mcap[topic]['messages']) == 50, topic
    js_r = by_rosbags['/joint_states']['messages'][7][1]
    js_m = by_mcap['/joint_states']['messages'][7][1]
    assert list(js_r.name) == list(js_m.name) == ['base_yaw_joint', 'wrist_yaw_joint']
    assert js_r.position[0] == pytest.approx(0.07) and np.isnan(js_r.position[1])
    assert js_m.position[0] == pytest.approx(0.07) and np.isnan(js_m.position[1])
    assert js_m.header.stamp.sec == 7 and js_m.header.frame_id == 'base_link'
    odom = by_mcap['/odom']['messages'][3][1]
    assert odom.pose.pose.position.x == 3.0 and odom.child_frame_id == 'base_link'
    diag = by_rosbags['/diagnostics']['messages'][4][1]
    assert [kv.value for kv in diag.status[1].values] == ['success', '4']
    assert by_mcap['/door_opening/phase']['messages'][-1][1].data == 'p49'
    assert by_rosbags['/arm/clutch/engaged']['messages'][3][1].data is False
    assert metadata['trial'] == {'door': 'human', 'theta3_0_rad': '0.5236', 'gamma_rad': '0.0'}
    assert metadata['outcome']['outcome'] == 'success'
    assert read_metadata(path) == metadata


def test_offered_qos_profiles_read_back_as_rosbag2_writes_them(tmp_path):
    path = tmp_path / 'qos.mcap'
    write_trial(path, 2).close()
    qos = read_with_rosbags(path)
    phase = qos['/door_opening/phase']['qos']
    assert len(phase) == 1
    assert phase[0].durability == QosDurability.TRANSIENT_LOCAL
    assert phase[0].reliability == QosReliability.RELIABLE and phase[0].depth == 1
    assert qos['/odom']['qos'][0].durability == QosDurability.VOLATILE
    by_mcap, _, _ = read_with_mcap_ros2(path)
    text = by_mcap['/door_opening/phase']['metadata']['offered_qos_profiles']
    parsed = yaml.safe_load(text)
    assert parsed[0]['durability'] == 'transient_local'
    assert parsed[0]['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert list(parsed[0]) == ['history', 'depth', 'reliability', 'durability', 'deadline',
                               'lifespan', 'liveliness', 'liveliness_lease_duration',
                               'avoid_ros_namespace_conventions']


def test_schema_has_every_nested_dependency_once():
    text = ros2msg_schema('nav_msgs/msg/Odometry')
    blocks = [line[5:] for line in text.splitlines() if line.startswith('MSG: ')]
    assert sorted(blocks) == sorted({
        'std_msgs/Header', 'builtin_interfaces/Time', 'geometry_msgs/PoseWithCovariance',
        'geometry_msgs/Pose', 'geometry_msgs/Point', 'geometry_msgs/Quaternion',
        'geometry_msgs/TwistWithCovariance', 'geometry_msgs/Twist', 'geometry_msgs/Vector3'})
    assert text.count('=' * 80 + '\nMSG: ') == len(blocks)
    assert not text.startswith('MSG:')  # the main definition comes first, unlabelled
    assert ros2msg_schema('sensor_msgs/JointState') == ros2msg_schema('sensor_msgs/msg/JointState')


def test_field_types_skips_constants_primitives_and_bounds():
    text = ('byte OK=0 # constant\nstring<=10 name\nKeyValue[] values\n'
            'geometry_msgs/Point[3] pts\nHeader h\nint32[<=4] small\n')
    assert field_types(text, 'diagnostic_msgs') == [
        ('diagnostic_msgs', 'KeyValue'), ('geometry_msgs', 'Point'), ('std_msgs', 'Header')]


def test_missing_definition_names_type_and_search_path(tmp_path):
    with pytest.raises(MessageDefinitionError, match='no_such_msgs/msg/Thing'):
        ros2msg_schema('no_such_msgs/msg/Thing')
    with pytest.raises(MessageDefinitionError, match=str(tmp_path)):
        ros2msg_schema('std_msgs/msg/String', prefixes=[tmp_path])
    with pytest.raises(MessageDefinitionError, match='not a message type'):
        ros2msg_schema('String')


def test_bad_settings_and_closed_writer_are_clear_errors(tmp_path):
    with pytest.raises(McapTrialError, match='compression'):
        TrialWriter(tmp_path / 'a.mcap', compression='gzip')
    with pytest.raises(McapTrialError, match='chunk_size'):
        TrialWriter(tmp_path / 'b.mcap', chunk_size_bytes=10)
    writer = write_trial(tmp_path / 'c.mcap', 1)
    writer.close()
    writer.close()  # twice is fine
    with pytest.raises(McapTrialError, match='closed'):
        writer.write('/cmd_vel', b'\x00\x01\x00\x00', 1)


def _chunk_ends(path: Path) -> list[int]:
    """File offsets just past each Chunk record (from the complete file)."""
    data = path.read_bytes()
    ends, pos = [], 8
    while pos + 9 <= len(data):
        opcode, length = data[pos], int.from_bytes(data[pos + 1:pos + 9], 'little')
        pos += 9 + length
        if opcode == 0x06:
            ends.append(pos)
        if opcode == 0x0F:  # DataEnd
            break
    return ends


def test_truncated_file_reads_up_to_its_last_complete_chunk(tmp_path):
    """A crash is a file cut anywhere: everything in complete chunks survives, in order."""
    full = tmp_path / 'full.mcap'
    write_trial(full, 200, chunk_size_bytes=2048).close()
    total = len(read_with_mcap_ros2(full)[0]['/joint_states']['messages'])
    ends = _chunk_ends(full)
    assert len(ends) > 5
    data = full.read_bytes()
    for cut in (ends[2] + 1, (ends[3] + ends[4]) // 2, ends[-1] - 3, ends[-1]):
        crashed = tmp_path / f'crashed-{cut}.mcap'
        crashed.write_bytes(data[:cut])
        assert not is_complete(crashed)
        fixed = tmp_path / f'fixed-{cut}.mcap'
        report = recover(crashed, fixed)
        assert not report.complete and report.error
        # the expected survivors: messages inside chunks that end at or before the cut
        prefix = tmp_path / f'prefix-{cut}.mcap'
        prefix.write_bytes(data[:max(e for e in ends if e <= cut)])
        expected = recover(prefix, tmp_path / f'expected-{cut}.mcap').messages
        assert report.messages == expected > 0
        by_rosbags = read_with_rosbags(fixed)
        by_mcap, metadata, _ = read_with_mcap_ros2(fixed)
        assert metadata['trial']['door'] == 'human'
        for topic in sample(0):
            seq_r = [m.header.stamp.sec for _, m in by_rosbags['/joint_states']['messages']]
            n = len(by_mcap[topic]['messages'])
            assert len(by_rosbags[topic]['messages']) == n
        assert seq_r == list(range(len(seq_r))) and 0 < len(seq_r) <= total
        assert read_metadata(crashed)['trial']['gamma_rad'] == '0.0'


def _read_both(path: Path) -> dict[str, int]:
    """topic -> message count, after checking rosbags and mcap-ros2 agree on a file as it lies."""
    by_rosbags = read_with_rosbags(path)
    by_mcap, _, _ = read_with_mcap_ros2(path)
    counts = {t: len(v['messages']) for t, v in by_mcap.items()}
    assert {t: len(v['messages']) for t, v in by_rosbags.items()} == counts
    return counts


def test_open_writer_file_opens_with_both_readers_after_each_commit(tmp_path):
    """No close() (as after SIGKILL): the file holds a summary and footer after every commit,
    so both readers open it as it lies, with what was committed."""
    now = [0.0]
    path = tmp_path / 'live.mcap'
    writer = write_trial(path, 10, flush_interval_s=0.5, clock=lambda: now[0])
    snap = tmp_path / 'snap.mcap'
    shutil.copyfile(path, snap)
    assert is_complete(snap) and not closed_cleanly(snap)
    assert sum(_read_both(snap).values()) == 0  # all still in the open chunk
    assert read_metadata(snap)['trial']['door'] == 'human'
    now[0] = 0.6
    assert writer.flush_if_due()
    assert not writer.flush_if_due()  # nothing pending
    shutil.copyfile(path, snap)
    assert _read_both(snap) == {topic: 10 for topic in sample(0)}
    msg_type, msg = sample(99)['/cmd_vel']
    now[0] = 1.2
    writer.write('/cmd_vel', bytes(TS.serialize_cdr(msg, msg_type)), 9 * 10**9)  # by interval
    shutil.copyfile(path, snap)
    by_mcap, _, _ = read_with_mcap_ros2(snap)
    assert by_mcap['/cmd_vel']['messages'][-1][1].linear.x == pytest.approx(9.9)
    assert recover(snap, tmp_path / 'r.mcap').complete  # recover() still takes such a file
    writer.close()
    assert is_complete(path) and closed_cleanly(path)
    assert read_metadata(path)[CLOSED_METADATA]['messages'] == str(10 * len(sample(0)) + 1)


def test_commits_overwrite_the_summary_so_the_file_grows_by_data_only(tmp_path):
    """Commits leave no stale summaries behind: a streaming read meets one footer, at the end."""
    now = [0.0]
    path = tmp_path / 'commits.mcap'
    writer = write_trial(path, 1, chunk_size_bytes=1 << 20, flush_interval_s=0.1,
                         clock=lambda: now[0])
    msg_type, msg = sample(1)['/cmd_vel']
    data = bytes(TS.serialize_cdr(msg, msg_type))
    for k in range(40):
        now[0] += 0.15
        writer.write('/cmd_vel', data, 2 * 10**9 + k)
    writer.close()
    assert writer.commits == 1 + 1 + 40 + 1  # open, trial metadata, each write, close
    opcodes = []
    raw = path.read_bytes()
    pos = 8
    while pos + 9 <= len(raw) - 8:
        opcodes.append(raw[pos])
        pos += 9 + int.from_bytes(raw[pos + 1:pos + 9], 'little')
    assert pos == len(raw) - 8 and opcodes.count(0x02) == 1 and opcodes[-1] == 0x02
    assert opcodes.count(0x0F) == 1  # one DataEnd
    assert _read_both(path)['/cmd_vel'] == 41


def _write_until_killed(path: str, flush_interval_s: float, ready) -> None:
    writer = TrialWriter(path, flush_interval_s=flush_interval_s, chunk_size_bytes=1 << 20)
    msg_type, msg = sample(3)['/joint_states']
    writer.add_topic('/joint_states', msg_type)
    data = bytes(TS.serialize_cdr(msg, msg_type))
    ready.set()
    while True:
        writer.write('/joint_states', data, time.monotonic_ns())
        time.sleep(0.001)


def _committed_messages(path: Path) -> int:
    try:
        with open(path, 'rb') as f:
            return make_reader(f).get_summary().statistics.message_count
    except Exception:  # noqa: BLE001 - read while a commit is being written: try again
        return 0


def test_sigkilled_writer_leaves_a_file_both_readers_open_losing_under_a_flush_interval(
        tmp_path):
    """A real process killed while writing at 1 kHz: no recovery step, at most one flush
    interval (plus a scheduling margin) lost."""
    path = tmp_path / 'killed.mcap'
    flush_interval_s = 0.2
    ctx = multiprocessing.get_context('fork')
    ready = ctx.Event()
    child = ctx.Process(target=_write_until_killed, args=(str(path), flush_interval_s, ready))
    child.start()
    try:
        assert ready.wait(10.0)
        wait_until(lambda: _committed_messages(path) >= 300, 10.0,
                   'the writer to commit 300 messages', poll_s=0.05)
        killed_ns = time.monotonic_ns()
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.join(5.0)
    assert child.exitcode == -signal.SIGKILL
    assert is_complete(path) and not closed_cleanly(path)
    counts = _read_both(path)
    by_mcap, _, _ = read_with_mcap_ros2(path)
    last_ns = by_mcap['/joint_states']['messages'][-1][0]
    assert counts['/joint_states'] > 100
    assert (killed_ns - last_ns) * 1e-9 < flush_interval_s + 0.2


def test_core_module_is_ros_free():
    tree = ast.parse(Path(mcap_writer.__file__).read_text())
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not {n for n in names if n.split('.')[0] in ('rclpy', 'rosbags')}


def test_a_failed_commit_keeps_its_records_for_the_next_one(tmp_path, monkeypatch):
    """A full disk for one commit: nothing is lost or duplicated once writing works again."""
    path = tmp_path / 'retry.mcap'
    writer = write_trial(path, 5, flush_interval_s=1e9)
    real_pwrite = os.pwrite

    def full_disk(*_args):
        raise OSError(28, 'No space left on device')
    monkeypatch.setattr(mcap_writer.os, 'pwrite', full_disk)
    with pytest.raises(OSError):
        writer.flush()
    monkeypatch.setattr(mcap_writer.os, 'pwrite', real_pwrite)
    assert _read_both(path) == {topic: 0 for topic in sample(0)}  # the last good commit
    writer.flush()
    assert _read_both(path) == {topic: 5 for topic in sample(0)}
    writer.close()
    assert _read_both(path) == {topic: 5 for topic in sample(0)} and closed_cleanly(path)
    # no summary of the failed commit left in the data: a streaming read gets it all
    report = recover(path, tmp_path / 'streamed.mcap')
    assert report.complete and report.messages == 5 * len(sample(0))
