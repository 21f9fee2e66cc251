"""trial_recorder as a real process on real DDS: the test plays the behavior (phases, result)
and the other nodes (their topics, with their QoS), then reads the bag with rosbags and
mcap-ros2-support, and runs `door_trials analyze` on it."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile
from rosbags.interfaces import QosDurability
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, String
from std_srvs.srv import Trigger

from atrv_recorder.mcap_writer import closed_cleanly, is_complete, read_metadata, recover
from atrv_testing.trial_bag_readers import read_with_mcap_ros2, read_with_rosbags
from rosharness import INSTALL, latched_qos, wait_status, wait_until

pytestmark = pytest.mark.system

PHASES = ['approach', 'position_arm', 'grasp', 'disengage', 'drive_away', 'release',
          'reengage', 'done']
LATCHED_TOPICS = {'/door_opening/phase', '/door_opening/result', '/arm/clutch/engaged'}
TYPES = {
    '/joint_states': JointState, '/odom': Odometry, '/cmd_vel': Twist, '/teleop/cmd_vel': Twist,
    '/door_opening/phase': String, '/door_opening/door_angle': Float64,
    '/door_opening/result': DiagnosticStatus, '/arm/clutch/engaged': Bool,
    '/diagnostics': DiagnosticArray, '/sim/ground_truth': JointState, '/sim/events': String,
}


class FakeStack:
    """Publishers for every recorded topic on the probe, with the QoS their real nodes use."""

    def __init__(self, probe) -> None:
        self.probe = probe
        self.pubs = {t: probe.publisher(t, cls, latched_qos() if t in LATCHED_TOPICS
                                        else QoSProfile(depth=500))
                     for t, cls in TYPES.items()}
        self.sent = {t: 0 for t in TYPES}

    def publish(self, topic: str, msg) -> None:
        self.pubs[topic].publish(msg)
        self.sent[topic] += 1

    def wait_recorder_subscribed(self, timeout_s: float = 15.0) -> None:
        def all_matched():
            return all(p.get_subscription_count() > 0 for p in self.pubs.values())
        wait_until(all_matched, timeout_s, 'trial_recorder subscribed to every topic')

    def tick(self, i: int, door_angle_rad: float) -> None:
        js = JointState(name=['base_yaw_joint', 'wrist_yaw_joint', 'wrist_pitch_joint'],
                        position=[0.01 * i, math.nan if i % 2 else 0.2, 0.0])
        js.header.stamp = self.probe.node.get_clock().now().to_msg()
        self.publish('/joint_states', js)
        odom = Odometry(child_frame_id='base_link')
        odom.header.frame_id = 'odom'
        odom.pose.pose.position.y = 0.01 * i
        self.publish('/odom', odom)
        self.publish('/cmd_vel', Twist())
        if i % 5 == 0:
            self.publish('/teleop/cmd_vel', Twist())
            self.publish('/sim/events', String(data=f'fault: tick {i}'))
            diag = DiagnosticArray()
            diag.status = [DiagnosticStatus(name='arm_driver', message='ok')]
            self.publish('/diagnostics', diag)
        self.publish('/door_opening/door_angle', Float64(data=door_angle_rad))
        self.publish('/sim/ground_truth', JointState(name=['door_hinge'],
                                                     position=[door_angle_rad + 0.01]))


def start_recorder(procs, out_dir: Path, **params):
    values = {'output_dir': str(out_dir), 'tail_s': 0.5, 'flush_interval_s': 0.2,
              'chunk_size_bytes': 8192, 'behavior_node': '/test_probe', **params}
    ros_args = []
    for k, v in values.items():
        ros_args += ['-p', f'{k}:={v}' if v != '' else f"{k}:=''"]
    return procs.start('atrv_recorder', 'trial_recorder', ros_args=ros_args)


def recording_inbox(probe):
    return probe.subscribe('/trial_recorder/recording', String, latched_qos())


def run_trial(stack: FakeStack, inbox, n_ticks: int, *, finish: bool = True) -> str:
    stack.publish('/door_opening/phase', String(data='idle'))
    t0 = time.monotonic()
    stack.publish('/door_opening/phase', String(data='approach'))
    path = inbox.wait_for(lambda m: m.data != '', 10.0, 'recording started', after=t0).data
    for i, phase in enumerate(PHASES[1:-1]):
        stack.publish('/door_opening/phase', String(data=phase))
        for k in range(n_ticks // 6):
            tick = i * (n_ticks // 6) + k
            stack.tick(tick, 0.02 * tick if phase == 'drive_away' else 0.0)
            time.sleep(0.01)  # pacing a 100 Hz publisher, not synchronisation
    if finish:
        stack.publish('/door_opening/result', DiagnosticStatus(
            name='door_opener', message='door open', values=[
                KeyValue(key='outcome', value='success'),
                KeyValue(key='max_opening_rad', value='0.44'),
                KeyValue(key='time_to_success_s', value='1.5')]))
        stack.publish('/door_opening/phase', String(data='done'))
    return path


def test_phase_driven_trial_reads_back_with_both_readers(procs, probe, tmp_path):
    probe.node.declare_parameter('gamma_rad', 0.5236)
    probe.node.declare_parameter('object', 'human_door')
    recorder = start_recorder(procs, tmp_path / 'bags')
    stack = FakeStack(probe)
    inbox = recording_inbox(probe)
    stack.wait_recorder_subscribed()
    stack.publish('/arm/clutch/engaged', Bool(data=True))  # latched before the trial
    t_before = time.monotonic()
    path = Path(run_trial(stack, inbox, 60))
    inbox.wait_for(lambda m: m.data == '', 10.0, 'recording stopped after the tail',
                   after=t_before + 0.1)
    assert recorder.alive()
    assert path.parent == tmp_path / 'bags' and is_complete(path) and closed_cleanly(path)

    by_rosbags = read_with_rosbags(path)
    by_mcap, metadata, profile = read_with_mcap_ros2(path)
    assert profile == 'ros2'
    for topic, cls in TYPES.items():
        type_name = cls.__module__.split('.')[0] + '/msg/' + cls.__name__
        assert by_rosbags[topic]['type'] == type_name, topic
        assert by_mcap[topic]['type'] == type_name, topic
        n_rb, n_m = len(by_rosbags[topic]['messages']), len(by_mcap[topic]['messages'])
        assert n_rb == n_m > 0, topic
    for topic in TYPES:
        if topic not in LATCHED_TOPICS:  # reliable, deep history: nothing may be lost
            ours = [m for _, m in by_mcap[topic]['messages'] if topic != '/diagnostics'
                    or m.status[0].name == 'arm_driver']  # the recorder adds its own
            assert len(ours) == stack.sent[topic], topic
    phases = [m.data for _, m in by_mcap['/door_opening/phase']['messages']]
    assert phases == ['idle', 'approach', *PHASES[1:]], phases
    assert [m.data for _, m in by_rosbags['/arm/clutch/engaged']['messages']] == [True]
    js = by_rosbags['/joint_states']['messages']
    assert js[3][1].position[0] == pytest.approx(0.03) and math.isnan(js[3][1].position[1])
    for topic in LATCHED_TOPICS:
        assert by_rosbags[topic]['qos'][0].durability == QosDurability.TRANSIENT_LOCAL, topic
    assert by_rosbags['/odom']['qos'][0].durability == QosDurability.VOLATILE

    assert metadata['trial']['trigger'] == 'phase'
    assert metadata['outcome']['outcome'] == 'success'
    assert metadata['outcome']['max_opening_rad'] == '0.44'
    assert metadata['parameters:/test_probe']['gamma_rad'] == '0.5236'
    assert metadata['parameters:/test_probe']['object'] == "'human_door'"

    # analyze on the recorded bag: table + CSV + one PNG per figure
    report_dir = tmp_path / 'report'
    exe = INSTALL / 'atrv_trials' / 'lib' / 'atrv_trials' / 'door_trials'
    result = subprocess.run([str(exe), 'analyze', str(path), '--out', str(report_dir)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert '| success |' in result.stdout
    csv = (report_dir / 'trials.csv').read_text().splitlines()
    assert len(csv) == 2
    row = dict(zip(csv[0].split(','), csv[1].split(',')))
    last_drive_tick = 3 * 10 + 9  # drive_away is the 4th of six phases, 10 ticks each
    # ground truth (door_hinge) is the estimate + 0.01 rad in this fake
    assert float(row['max_opening_deg']) == pytest.approx(
        math.degrees(0.02 * last_drive_tick + 0.01), abs=0.01)
    assert float(row['max_opening_est_deg']) == pytest.approx(
        math.degrees(0.02 * last_drive_tick), abs=0.01)
    assert row['outcome'] == 'success' and row['time_to_success_s'] == '1.50'
    assert int(row['collisions']) == 0
    pngs = sorted(report_dir.glob('*.png'))
    assert pngs and all(p.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' for p in pngs)


def test_manual_services_start_and_stop_a_recording(procs, probe, tmp_path):
    start_recorder(procs, tmp_path / 'bags', follow_phases=False, behavior_node='')
    stack = FakeStack(probe)
    stack.wait_recorder_subscribed()
    reply = probe.call('/trial_recorder/stop', Trigger)
    assert not reply.success and 'not recording' in reply.message
    reply = probe.call('/trial_recorder/start', Trigger)
    assert reply.success
    path = Path(reply.message)
    for i in range(20):
        stack.tick(i, 0.0)
        time.sleep(0.01)  # pacing a 100 Hz publisher, not synchronisation
    stack.publish('/door_opening/phase', String(data='done'))  # ignored: manual recording
    time.sleep(0.8)  # longer than tail_s: a phase-driven stop would have happened by now
    assert not closed_cleanly(path)
    reply = probe.call('/trial_recorder/stop', Trigger)
    assert reply.success and reply.message == str(path)
    assert is_complete(path) and closed_cleanly(path)
    by_mcap, metadata, _ = read_with_mcap_ros2(path)
    assert metadata['trial']['trigger'] == 'service'
    assert 'outcome' not in metadata
    assert len(by_mcap['/joint_states']['messages']) == 20


def _committed(path: Path, topic: str) -> int:
    """Messages of `topic` in the file as it lies, read with both readers (0 while a commit is
    being written)."""
    try:
        n = len(read_with_mcap_ros2(path)[0].get(topic, {}).get('messages', []))
        assert len(read_with_rosbags(path).get(topic, {}).get('messages', [])) == n
        return n
    except Exception:  # noqa: BLE001 - read during a commit's write: try again
        return 0


def test_sigkill_mid_trial_leaves_a_file_both_readers_open_as_it_lies(procs, probe, tmp_path):
    recorder = start_recorder(procs, tmp_path / 'bags', behavior_node='', flush_interval_s=1.0)
    stack = FakeStack(probe)
    inbox = recording_inbox(probe)
    diag = probe.subscribe('/diagnostics', DiagnosticArray)
    stack.wait_recorder_subscribed()
    path = Path(run_trial(stack, inbox, 120, finish=False))
    status = wait_status(diag, 'trial_recorder', lambda s: s.message == 'recording',
                         after=time.monotonic())
    values = {kv.key: kv.value for kv in status.values}
    assert values['state'] == 'recording' and values['file'] == str(path)
    assert int(values['messages_written']) > 0 and status.level == b'\x00'
    sent_before_wait = stack.sent['/joint_states']
    # the trial so far is committed (summary and footer) with the file still open
    wait_until(lambda: _committed(path, '/joint_states') == sent_before_wait, 10.0,
               'every /joint_states message sent so far committed', poll_s=0.2)
    for i in range(150):  # 1.5 s more at 100 Hz, then the kill
        stack.tick(1000 + i, 0.0)
        time.sleep(0.01)  # pacing a 100 Hz publisher, not synchronisation
    killed_ns = time.time_ns()
    os.kill(recorder.pid, signal.SIGKILL)
    recorder.popen.wait(timeout=5)
    assert recorder.popen.returncode == -signal.SIGKILL
    assert is_complete(path) and not closed_cleanly(path)

    by_rosbags = read_with_rosbags(path)
    by_mcap, metadata, _ = read_with_mcap_ros2(path)
    n = len(by_mcap['/joint_states']['messages'])
    assert n == len(by_rosbags['/joint_states']['messages'])
    assert n > sent_before_wait  # some of the last 1.5 s, with no recovery step
    # log times are the recorder's receive times: the loss is the time since its last commit
    # (flush_interval_s, 1 s) plus what a loaded machine had not yet handed to its callbacks
    lost_s = (killed_ns - by_mcap['/joint_states']['messages'][-1][0]) * 1e-9
    print(f'SIGKILLed recorder: the file ends {lost_s:.2f} s before the kill')
    assert lost_s < 1.0 + 1.0, lost_s
    assert metadata['trial']['trigger'] == 'phase'
    assert read_metadata(path)['trial']['trigger'] == 'phase'
    for topic in ('/odom', '/door_opening/door_angle', '/sim/ground_truth'):
        assert len(by_rosbags[topic]['messages']) == len(by_mcap[topic]['messages']) > 0
    report = recover(path, tmp_path / 'recovered.mcap')  # still takes such a file
    assert report.complete and report.messages == sum(len(v['messages'])
                                                      for v in by_mcap.values())


def test_a_file_that_cannot_be_created_is_an_error_on_diagnostics(procs, probe, tmp_path):
    blocker = tmp_path / 'not_a_dir'
    blocker.write_text('')
    start_recorder(procs, blocker / 'bags', follow_phases=False, behavior_node='')
    diag = probe.subscribe('/diagnostics', DiagnosticArray)
    wait_status(diag, 'trial_recorder', lambda s: s.message == 'idle', timeout_s=15.0)
    reply = probe.call('/trial_recorder/start', Trigger)
    assert not reply.success
    status = wait_status(diag, 'trial_recorder', lambda s: s.level == b'\x02',
                         after=time.monotonic() - 0.5)
    values = {kv.key: kv.value for kv in status.values}
    assert values['state'] == 'error' and status.message.startswith('error: cannot create')
    assert str(blocker) in values['last_error'] and values['file'] == ''


def test_bad_parameters_are_refused_by_name(procs, tmp_path):
    proc = start_recorder(procs, tmp_path, compression='gzip')
    wait_until(lambda: not proc.alive(), 15.0, 'recorder to refuse its parameters')
    assert proc.popen.returncode != 0
    assert "parameter 'compression'" in proc.log()


def test_missing_publishers_never_block_a_recording(procs, probe, tmp_path):
    """No topic has a publisher: a manual recording still yields a valid (empty) file."""
    start_recorder(procs, tmp_path / 'bags', behavior_node='/nobody')
    # stop is safe to repeat while idle: it lets the new server match this client before the
    # start (which is not), whose reply Fast DDS could otherwise drop as a first response
    reply = probe.call('/trial_recorder/stop', Trigger, resend_s=1.0)
    assert not reply.success and 'not recording' in reply.message
    reply = probe.call('/trial_recorder/start', Trigger)
    assert reply.success
    reply = probe.call('/trial_recorder/stop', Trigger)
    path = Path(reply.message)
    assert is_complete(path)
    by_mcap, metadata, _ = read_with_mcap_ros2(path)
    assert 'trial' in metadata
    assert 'parameters:/nobody' not in read_metadata(path)

