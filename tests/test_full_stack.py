"""Acceptance on the whole simulated stack, asserted on ground truth.

Real processes: sim_world (MuJoCo behind the rFLEX, PowerCube-over-SLCAN and Firmata emulators
on ptys in the test's own directory), arm_driver, base_bridge, door_opener (and the
trial_recorder in the demo run), all from config/sim.yaml through the same
`trial_stack.stack_parameters` the demo uses. The test talks to them over ROS only and judges
by /sim/ground_truth, never by the behaviour's own estimate.

- the demo (`door_trials demo`, human door, planner's choice, on noisy wheel odometry) exits
  0, and its bag's ground truth shows the door past the eq. 9 angle; cage, drawer and cabinet
  likewise on FullStack;
- a start pose the kinematics predicts to fail reports failure with its reason, and the robot
  ends stopped with the clutches engaged (never a false success);
- teleop during drive_away: the base follows teleop at once and the trial aborts;
- e-stop during drive_away: base and arm at rest within 0.3 s;
- door_opener stopped for a second in the approach and in drive_away (a loaded machine)
  carries on with the trial.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import Twist
from stack import (
    FROM_GRASP,
    FROM_GRASP_NOT_READY,
    FullStack,
    at_rest,
    base_speed_mps,
    magnet_error_m,
    placed_at_grasp,
    sample_speed_mps,
)
from std_msgs.msg import Bool

from atrv_common.profiles import load_objects
from atrv_testing.trial_bag_readers import read_with_mcap_ros2, read_with_rosbags
from door_opening_behavior.kinematics import load_robot, model_for, success_threshold
from rosharness import CONFIG, INSTALL, REPO_ROOT, latched_qos

pytestmark = pytest.mark.system

TRIAL_TIMEOUT_S = 120.0


def _stop_by_pid(proc: subprocess.Popen) -> None:
    """End the demo by its PID: SIGINT first (it ends its own parts by PID), then harder."""
    for sig, wait_s in ((signal.SIGINT, 20.0), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if proc.poll() is not None:
            return
        os.kill(proc.pid, sig)
        try:
            proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            continue


# The demo trial runs on noisy wheel odometry (sim_world's encoder noise, 1 sigma after 1 m /
# 1 rad): the approach ends a few millimetres from where odometry says, and the magnet must
# still find the plate (README, Simulation, for what residual slip adds).
DEMO_OVERRIDES = ('sim_world:encoder_noise_m_per_sqrt_m:=0.001',
                  'sim_world:encoder_noise_rad_per_sqrt_rad:=0.002')


def test_demo_opens_the_human_door_end_to_end(tmp_path):
    """The README's first command; the lifecycle manager brings the drivers up."""
    door_trials = INSTALL / 'atrv_trials' / 'lib' / 'atrv_trials' / \
        'door_trials'
    out = tmp_path / 'demo'
    overrides = [arg for o in DEMO_OVERRIDES for arg in ('-p', o)]
    proc = subprocess.Popen([str(door_trials), 'demo', '--out', str(out), *overrides],
                            cwd=REPO_ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        stdout, _ = proc.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        _stop_by_pid(proc)
        stdout = proc.stdout.read() if proc.stdout else ''
        pytest.fail(f'door_trials demo did not finish within 240 s:\n{stdout}')
    finally:
        _stop_by_pid(proc)
    assert proc.returncode == 0, stdout
    assert 'outcome: success' in stdout, stdout
    assert 'lifecycle_manager: active: arm_driver, base_bridge' in stdout, stdout
    assert re.search(r'phase drive_away +door +\d+\.\d deg', stdout), 'progress shown'
    bag = Path(re.search(r'^bag: +(\S+)$', stdout, re.M).group(1))
    plot = Path(re.search(r'^plot: +(\S+)$', stdout, re.M).group(1))
    assert bag.is_file() and plot.is_file() and plot.stat().st_size > 0

    # Ground truth, as the recorder captured /sim/ground_truth during the trial.
    topics, metadata, profile = read_with_mcap_ros2(bag)
    # Both independent readers decode every recorded topic to its type.
    assert profile == 'ros2'
    by_rosbags = read_with_rosbags(bag)
    assert set(by_rosbags) == set(topics)
    for name, entry in topics.items():
        assert by_rosbags[name]['type'] == entry['type'], name
        assert len(by_rosbags[name]['messages']) == len(entry['messages']), name
    for name in ('/sim/ground_truth', '/joint_states', '/odom', '/door_opening/phase'):
        assert topics[name]['messages'], f'{name} was recorded'
    # The trial parameters and the outcome are MCAP metadata.
    assert metadata['outcome']['outcome'] == 'success', metadata.get('outcome')
    params = metadata.get('parameters:/door_opener', {})
    assert 'object_profile' in params and 'drive_speed_mps' in params, sorted(metadata)
    truth = [(t, dict(zip(m.name, m.position))) for t, m in
             topics['/sim/ground_truth']['messages']]
    target = success_threshold(load_objects(CONFIG / 'doors.yaml')['human'])
    assert target == pytest.approx(math.radians(75.5), abs=math.radians(0.3))   # eq. 9
    peak = max(pos['door_hinge'] for _, pos in truth)
    assert peak >= target, f'ground truth peak {math.degrees(peak):.1f} deg'
    result = topics['/door_opening/result']['messages'][-1][1]
    kv = {v.key: v.value for v in result.values}
    assert kv['outcome'] == 'success', kv
    time_to_success = float(kv['time_to_success_s'])
    assert 0.3 < time_to_success < 5.0, kv
    # The door really was past the target when the behaviour said so (give it 0.3 s).
    phases = topics['/door_opening/phase']['messages']
    t_drive = next(t for t, m in phases if m.data == 'drive_away') * 1e-9
    crossed = next(t * 1e-9 for t, pos in truth if pos['door_hinge'] >= target)
    assert crossed - t_drive <= time_to_success + 0.3, (crossed - t_drive, time_to_success)
    # The approach, at the base's limits with the arm going out, never touched the wall or
    # the door (sim_world's contact events).
    t_arm = next(t for t, m in phases if m.data == 'position_arm')
    touched = [m.data for t, m in topics.get('/sim/events', {}).get('messages', [])
               if t <= t_arm and m.data.split(':', 1)[0].strip() == 'collision']
    assert not touched, touched
    backed_m = _check_backoff(topics, truth, phases)
    print(f'demo: drive_away to eq. 9 (ground truth) {crossed - t_drive:.2f} s, '
          f'reported {time_to_success:.2f} s, peak {math.degrees(peak):.1f} deg, backed off '
          f'{backed_m:.3f} m')
    _check_replay_ready(bag, out, tmp_path / 'replay', door_trials)


def _check_backoff(topics: dict, truth: list[tuple[int, dict[str, float]]],
                   phases: list) -> float:
    """After the release the base drove sim.yaml's `backoff_m` on along its heading while the
    pins went back in, touching nothing (ground truth and sim_world's contact events); returns
    the distance."""
    params = yaml.safe_load((CONFIG / 'sim.yaml').read_text())
    backoff_m = params['door_opener']['ros__parameters']['backoff_m']
    t_reengage = next(t for t, m in phases if m.data == 'reengage')
    t_done = next(t for t, m in phases if m.data == 'done')
    start = next(pos for t, pos in truth if t >= t_reengage)
    end = next(pos for t, pos in truth if t >= t_done)
    dx, dy = end['base_x'] - start['base_x'], end['base_y'] - start['base_y']
    backed_m = math.hypot(dx, dy)
    assert backed_m == pytest.approx(backoff_m, abs=0.02), backed_m
    along = math.remainder(math.atan2(dy, dx) - start['base_yaw'], math.tau)
    assert abs(along) < math.radians(5.0), math.degrees(along)     # forward, not back
    # the pins were re-engaged (the clutch topic says so) only after the base had left
    engaged = [t for t, m in topics['/arm/clutch/engaged']['messages']
               if t >= t_reengage and m.data]
    assert engaged and engaged[0] <= t_done
    moved_before = [pos for t, pos in truth if t_reengage <= t <= engaged[0]]
    assert math.hypot(moved_before[-1]['base_x'] - start['base_x'],
                      moved_before[-1]['base_y'] - start['base_y']) > 0.01
    t_release = next(t for t, m in phases if m.data == 'release')
    touched = [m.data for t, m in topics.get('/sim/events', {}).get('messages', [])
               if t >= t_release and m.data.split(':', 1)[0].strip() == 'collision']
    assert not touched, touched
    return backed_m


def _check_replay_ready(bag: Path, out: Path, replay_dir: Path, door_trials: Path) -> None:
    """The demo's bag as a 3D viewer needs it: the URDF and door_opener's scene recorded,
    the demo's top-down replay pictures made, and `analyze --replay` adding the transforms in
    a copy that rosbags decodes in full."""
    from PIL import Image

    gif, stills = out / f'{bag.stem}_replay.gif', out / f'{bag.stem}_key_moments.png'
    with Image.open(gif) as image:
        assert image.n_frames >= 40 and image.size[0] >= 400, (image.n_frames, image.size)
    assert stills.stat().st_size > 10_000
    t0 = time.monotonic()
    result = subprocess.run([str(door_trials), 'analyze', str(bag), '--out', str(replay_dir),
                             '--replay', '--no-plots'], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert '1/1 bags' in result.stderr, result.stderr
    copy = read_with_rosbags(replay_dir / f'{bag.stem}_replay.mcap')
    print(f'analyze --replay: {time.monotonic() - t0:.1f} s')
    urdf = copy['/robot_description']['messages'][-1][1].data
    assert '<robot name="atrv"' in urdf and 'wrist_yaw_joint' in urdf
    frames = {(tf.header.frame_id, tf.child_frame_id)
              for _, msg in copy['/tf']['messages'] for tf in msg.transforms}
    assert frames == {('odom', 'base_link'), ('arm_mount_link', 'arm_link'),
                      ('arm_link', 'wrist_link'), ('wrist_link', 'hand_link')}, frames
    static = {tf.child_frame_id for _, msg in copy['/tf_static']['messages']
              for tf in msg.transforms}
    assert static == {'arm_mount_link', 'magnet_link'}
    scenes = copy['/door_opening/scene']['messages']
    assert copy['/door_opening/scene']['type'] == 'visualization_msgs/msg/MarkerArray'
    last = {m.ns: m for m in scenes[-1][1].markers if m.ns}
    assert {'hinge', 'wall', 'leaf', 'planned_path', 'predicted_opening',
            'reached_opening'} <= set(last), sorted(last)
    # the scene's door is where door_opener was told it is (config/sim.yaml: 1.0, -1.5, 0)
    assert (last['hinge'].pose.position.x, last['hinge'].pose.position.y) == pytest.approx(
        (1.0, -1.5), abs=1e-6)
    _check_sweep_sheet(bag, replay_dir)


def _check_sweep_sheet(bag: Path, out: Path) -> None:
    """A sweep's small-multiples sheet drawn from this recorded trial and a pose not run: the
    trial's panel (above) framed in its outcome's colour with its track and door drawn, the
    other grey."""
    import numpy as np
    from PIL import Image

    from atrv_trials import analysis, replay_picture

    trial = analysis.load_trial(bag)
    theta3, gamma = analysis.trial_pose(trial)
    other = analysis.NotRun(theta3 + math.radians(30.0), gamma, 'cannot be reached')
    sheet = replay_picture.sweep_sheet([trial, other], out / 'sheet.png', title='demo')
    with Image.open(sheet) as image:
        rgb = np.asarray(image.convert('RGB')).astype(int)
    assert rgb.shape[0] > 250 and rgb.shape[1] > 100, rgb.shape
    coloured = (rgb.max(axis=2) - rgb.min(axis=2)) > 80
    upper, lower = coloured[:rgb.shape[0] // 2].sum(), coloured[rgb.shape[0] * 3 // 5:].sum()
    assert upper > 500 and lower < 50, (upper, lower)


# The 30 kg cage leaf pulled at the full 1 m/s loads the magnet to 118-147 N (sim_world's
# 'released (peak ...)' event, three runs) against its 150 N breakaway, and broke away once in
# four runs. At 0.8 m/s the peaks were 43-57 N (three runs). The paper, too,
# found opening speed bounded by what its magnet could hold.
DRIVE_SPEED_MPS = {'cage': 0.8}


@pytest.mark.parametrize('name', ['cage', 'drawer', 'cabinet'])
def test_object_opens_with_the_planners_choice(procs, probe, tmp_path, name):
    params = {'object_profile': name}
    if name in DRIVE_SPEED_MPS:
        params['drive_speed_mps'] = DRIVE_SPEED_MPS[name]
    stack = FullStack(procs, probe, tmp_path, door_opener=params).start()
    message = stack.start_trial()
    assert 'planner' in message, message
    t_drive = stack.wait_phase('drive_away', TRIAL_TIMEOUT_S)
    t_release = stack.wait_phase('release', 30.0)
    result = stack.wait_result(TRIAL_TIMEOUT_S)
    assert result['outcome'] == 'success', result
    time_to_success = float(result['time_to_success_s'])
    assert 0.1 < time_to_success < 15.0, result
    peak = stack.truth_max(stack.object_joint)
    assert peak >= stack.target, (f'{name}: ground truth peak {peak:.3f} < target '
                                  f'{stack.target:.3f} ({result})')
    # Joint conventions: sim_world's joints, read as the paper's theta4/theta3, close
    # the chain onto the handle all through the pull.
    robot = load_robot(CONFIG / 'robot.yaml')
    model = model_for(load_objects(CONFIG / 'doors.yaml')[name], robot.arm)
    rows = [pos for ts, pos, _ in stack.truth_since(t_drive) if ts <= t_release]
    assert len(rows) > 10
    worst = max(magnet_error_m(pos, robot, model, stack.object_joint) for pos in rows)
    assert worst < 0.02, f'{name}: magnet {worst * 1000:.1f} mm off the handle (paper chain)'
    print(f'{name}: paper chain vs handle during the pull: worst {worst * 1000:.1f} mm')

    unit = 'm' if stack.object_joint == 'drawer_slide' else 'rad'
    print(f'{name}: {message}; ground truth peak {peak:.3f} {unit} (target {stack.target:.3f}),'
          f' estimate {result[f"max_opening_{unit}"]}, predicted max '
          f'{result[f"predicted_max_opening_{unit}"]}, {time_to_success:.2f} s to success')


def test_start_pose_predicted_to_fail_reports_failure_and_ends_safe(procs, probe, tmp_path):
    # theta3(0) 30 deg, gamma 0: the arm stretches after ~0.6 m with the door near 50 deg.
    # The straight drive's failure (auto would correct this pose, which falls short as well).
    stack = FullStack(procs, probe, tmp_path, door_opener={
        'object_profile': 'human', 'theta3_0': math.radians(30.0), 'gamma': 0.0,
        'course_correction': False}).start()
    result = stack.run_trial(TRIAL_TIMEOUT_S)
    assert result['outcome'] == 'failure', result
    assert result['predicted_success'] == 'false', result
    assert 'kinematic limit' in result['reason'] and 'arm_stretched' in result['reason'], result
    peak = stack.truth_max('door_hinge')
    assert 0.3 < peak < stack.target, f'ground truth peak {math.degrees(peak):.1f} deg'
    # Ends stopped (ground truth) with the pins locked (the driver's sensors).
    # The pins report locked as soon as they seat, while a joint may still be catching its
    # spring's return swing: allow it a moment to stop.
    stack.wait_at_rest(1.0, base_tolerance=0.01, joint_tolerance=0.02)
    assert stack.engaged.latest() is not None and stack.engaged.latest().data is True


class _Repeat:
    """Publish a message at a fixed rate from a thread until stopped (a joystick)."""

    def __init__(self, pub, msg, period_s: float = 0.05) -> None:
        self._stop = threading.Event()
        self.first_s: float | None = None

        def run():
            while not self._stop.is_set():
                pub.publish(msg)
                if self.first_s is None:
                    self.first_s = time.monotonic()
                self._stop.wait(period_s)
        self._thread = threading.Thread(target=run, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


def test_teleop_during_drive_away_takes_the_base_and_aborts(procs, probe, tmp_path):
    # from 30/60 at 1 m/s the drive could not stop inside the workspace: door_opener refuses
    stack = FullStack(procs, probe, tmp_path,
                      door_opener={'object_profile': 'human', 'drive_speed_mps': 0.8},
                      extra=placed_at_grasp()).start()
    ok, message = stack.call_start(FROM_GRASP, FROM_GRASP_NOT_READY)
    assert ok, message
    t_drive = stack.wait_phase('drive_away', 15.0)
    stack.truth.wait_for(lambda m: sample_speed_mps(m) > 0.3,
                         3.0, 'the base pulling the door', after=t_drive)
    teleop_mps = 0.2
    twist = Twist()
    twist.linear.x = teleop_mps
    joystick = _Repeat(probe.publisher('/teleop/cmd_vel', Twist), twist)
    try:
        stack.source.wait_for(lambda m: m.data == 'teleop', 1.0, 'source teleop',
                              after=time.monotonic() - 0.2)
        t0 = joystick.first_s
        # The bridge ramps at max_accel (1 m/s^2) from the drive-away speed to the teleop one.
        stack.truth.wait_for(lambda m: abs(sample_speed_mps(m) - teleop_mps) < 0.05,
                             2.0, 'the base at the teleop speed', after=t0)
        result = stack.wait_result(15.0)
        assert result['outcome'] == 'aborted' and 'teleop' in result['reason'], result
        assert result['aborted_in'] == 'drive_away', result
        # Still the operator's base after the abort: the behaviour commands nothing against it.
        t1 = time.monotonic()
        stack.truth.wait_for(lambda m: True, 2.0, 'ground truth', after=t1 + 0.5)
        for _, pos, vel in stack.truth_since(t1 + 0.2):
            assert abs(base_speed_mps(pos, vel) - teleop_mps) < 0.05, vel
    finally:
        joystick.stop()


SETTLE_S = 0.1


def test_e_stop_during_drive_away_stops_base_and_arm_at_the_e_stop_deceleration(procs, probe,
                                                                               tmp_path):
    """At rest within the e-stop ramp from the speed it had (base_bridge's e_stop_decel_mps2)
    plus 0.3 s of latency and settling."""
    decel = yaml.safe_load((CONFIG / 'sim.yaml').read_text())['base_bridge'][
        'ros__parameters']['e_stop_decel_mps2']
    stack = FullStack(procs, probe, tmp_path, door_opener={'object_profile': 'human'}).start()
    e_stop = probe.publisher('/e_stop', Bool, qos=latched_qos())
    stack.start_trial()
    t_drive = stack.wait_phase('drive_away', 90.0)
    moving = stack.truth.wait_for(lambda m: sample_speed_mps(m) > 0.4,
                                  3.0, 'the base pulling the door', after=t_drive)
    t_stop = time.monotonic()
    e_stop.publish(Bool(data=True))
    try:
        first = stack.wait_at_rest(3.0, after=t_stop)
        # At rest means settled: the first sample from which every sample for SETTLE_S is at
        # rest (a single sample under the tolerances mid-settling is not yet rest).
        stack.truth.wait_for(lambda m: True, 3.0, 'ground truth', after=first + 1.0 + SETTLE_S)
        rows = stack.truth.stamped_since(t_stop)
        t_rest = next((t for t, _ in rows if t >= first and all(
            at_rest(m) for u, m in rows if t <= u <= t + SETTLE_S)), None)
        assert t_rest is not None, 'base and arm never settled at rest'
        speed = max(sample_speed_mps(moving), sample_speed_mps(stack.truth.since(t_stop)[0]))
        assert t_rest - t_stop <= speed / decel + 0.3, \
            f'at rest {t_rest - t_stop:.3f} s after the e-stop from {speed:.2f} m/s'
        # ...and they stay at rest while the e-stop latches.
        later = [m for t, m in rows if t_rest <= t <= t_rest + 1.0]
        assert all(at_rest(m) for m in later)
        result = stack.wait_result(20.0)
        assert result['outcome'] == 'aborted' and 'e-stop' in result['reason'], result
        print(f'e-stop: base and arm at rest {t_rest - t_stop:.3f} s after the message')
    finally:
        e_stop.publish(Bool(data=False))



def test_door_opener_stalled_mid_trial_carries_on(procs, probe, tmp_path):
    """A loaded machine can stop door_opener for longer than the odometry timeout; CI saw
    'odometry lost' 0.85 s into the approach while the bridge published on. Afterwards its
    executor runs the tick before the queued /odom callbacks: that is our stall, not lost
    odometry. In drive_away the base also runs on unseen until the bridge's command timeout
    stops it, which the progress check took for a breakaway. Stopped here with SIGSTOP for
    twice the odometry timeout, by its PID, once in each phase that moves the base."""
    stall_s = 1.0
    # twice the odometry timeout of the robot's default (sim.yaml allows the simulator more)
    stack = FullStack(procs, probe, tmp_path, door_opener={
        'object_profile': 'human', 'odom_timeout_s': 0.5}).start()
    opener = next(p for p in procs.procs if p.name == 'door_opener')

    def stall() -> None:
        os.kill(opener.pid, signal.SIGSTOP)
        try:
            time.sleep(stall_s)     # the stimulus itself: how long the process is stopped
        finally:
            os.kill(opener.pid, signal.SIGCONT)
        # No assertion on /odom during the stall: had the bridge really stopped publishing,
        # door_opener would (rightly) abort on lost odometry after the stall and this fails.
        # In one clean-clone run this probe held only 2 /odom messages from the stall when it
        # looked (cause not found), so the count is informational.
        print(f'/odom messages at the probe during the stall: '
              f'{len(stack.odom.stamped_since(time.monotonic() - stall_s))}')

    stack.start_trial()
    t_approach = stack.wait_phase('approach', 30.0)
    stack.odom.wait_for(lambda m: abs(m.twist.twist.linear.x) > 0.05
                        or abs(m.twist.twist.angular.z) > 0.05,
                        30.0, 'the base moving in the approach', after=t_approach)
    stall()
    t_drive = stack.wait_phase('drive_away', TRIAL_TIMEOUT_S)
    stack.truth.wait_for(lambda m: sample_speed_mps(m) > 0.3, 3.0, 'the base pulling the door',
                         after=t_drive)
    stall()
    result = stack.wait_result(TRIAL_TIMEOUT_S)
    assert result['outcome'] == 'success', result
    stalls = re.findall(r'this process stalled ([0-9.]+) s between ticks in (\w+)',
                        result['notes'])
    for phase in ('approach', 'drive_away'):
        assert any(float(g) >= stall_s and p == phase for g, p in stalls), result
    peak = stack.truth_max('door_hinge')
    assert peak >= stack.target, f'ground truth peak {math.degrees(peak):.1f} deg'
    print(f"stalled door_opener {stall_s:.1f} s in the approach and in drive_away: "
          f"{result['reason']}; ground truth peak {math.degrees(peak):.1f} deg")


def test_course_correction_opens_the_human_door_where_the_straight_drive_stops_short(
        procs, probe, tmp_path):
    # theta3(0) 30 deg, gamma 30 deg: driving straight, the behaviour brakes for the arm's
    # reach near 52 deg (in process, 0.5 m/s); re-planning the heading passes 75.5 deg.
    # 0.3 m/s: three runs peaked at 59-65 N on the magnet; at 0.5 m/s one of two broke away
    # (151.5 N of 150) as the curve pulled the arm towards its reach.
    # Not about the approach: the simulated robot starts on the handle, the trial at the grasp
    # (whose course-corrected plan takes door_opener about a second). course_correction is
    # sim.yaml's auto: door_opener corrects this pose because the straight drive falls short.
    stack = FullStack(procs, probe, tmp_path, door_opener={
        'object_profile': 'human', 'drive_speed_mps': 0.3},
        extra=placed_at_grasp(math.radians(30.0), math.radians(30.0))).start()
    ok, message = stack.call_start(FROM_GRASP, FROM_GRASP_NOT_READY)
    assert ok, message
    result = stack.wait_result(TRIAL_TIMEOUT_S)
    peak = stack.truth_max('door_hinge')
    print(f'course-corrected 30/30: {result}; ground truth peak {math.degrees(peak):.1f} deg')
    assert result['outcome'] == 'success', result
    assert result['drive_strategy'] == 'course_correction', result
    assert 'course-corrected: predicted to open' in result['planned_by'], result
    assert peak >= stack.target, f'ground truth peak {math.degrees(peak):.1f} deg'
