"""`door_trials demo` on a broken or interrupted stack: the exit status names what happened.

The demo runs for real (its own domain, real processes, real graph checks); the install space it
is pointed at (--install) holds, for the parts a test is not about, a minimal rclpy node that
stands in for them (these tests are about the demo, not the physics), and a broken arm_driver:
one that exits at start-up, one that never joins the graph, or none at all.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from rosharness import INSTALL, REPO_ROOT, wait_until

pytestmark = pytest.mark.system

STUB_NODE = f"""#!{sys.executable}
import os, sys, rclpy
open(os.environ['STUB_PID_DIR'] + '/' + os.path.basename(sys.argv[0]), 'w').write(str(os.getpid()))
from rclpy.lifecycle import LifecycleNode
from sensor_msgs.msg import JointState
rclpy.init(args=sys.argv)
node = LifecycleNode('stub')  # already active: the lifecycle manager finds it so and leaves it
node.trigger_configure()
node.trigger_activate()
truth = node.create_publisher(JointState, '/sim/ground_truth', 1)  # sim_world's "world is up"
try:
    rclpy.spin(node)
except BaseException:
    pass
"""
CRASHING = f"""#!{sys.executable}
import sys
print('arm_driver: cannot open CAN adapter /dev/does-not-exist', flush=True)
sys.exit(3)
"""
SILENT = f"""#!{sys.executable}
import os, sys, time
open(os.environ['STUB_PID_DIR'] + '/arm_driver', 'w').write(str(os.getpid()))
time.sleep(600)  # what is tested: alive, but never on the graph (the demo ends it by PID)
"""


def make_install(root: Path, arm_driver: str | None) -> Path:
    install = root / 'install'
    for pkg in ('atrv_sim', 'door_opening_behavior'):
        (install / pkg / 'lib' / pkg).mkdir(parents=True, exist_ok=True)
    sim = install / 'atrv_sim' / 'lib' / 'atrv_sim' / 'sim_world'
    sim.write_text(STUB_NODE)
    sim.chmod(0o755)
    if arm_driver is not None:
        d = install / 'clutch_arm_driver' / 'lib' / 'clutch_arm_driver'
        d.mkdir(parents=True)
        (d / 'arm_driver').write_text(arm_driver)
        (d / 'arm_driver').chmod(0o755)
    return install


@pytest.mark.parametrize('arm_driver, expected', [
    (CRASHING, ['process exited with status 3', 'cannot open CAN adapter']),
    (SILENT, ['never came up', 'node /arm_driver not on the graph']),
    (None, ['cannot start clutch_arm_driver/arm_driver']),
], ids=['exits-at-startup', 'never-joins-graph', 'not-installed'])
def test_broken_arm_driver_fails_the_demo_naming_it(tmp_path, arm_driver, expected):
    pid_dir = tmp_path / 'pids'
    pid_dir.mkdir()
    install = make_install(tmp_path, arm_driver)
    door_trials = INSTALL / 'atrv_trials' / 'lib' / 'atrv_trials' / \
        'door_trials'
    t0 = time.monotonic()
    result = subprocess.run(
        [str(door_trials), 'demo', '--install', str(install), '--out', str(tmp_path / 'out'),
         '--startup-timeout-s', '4'],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=120,
        env={**os.environ, 'STUB_PID_DIR': str(pid_dir)})
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'FAILED: arm_driver:' in result.stderr, result.stderr
    for text in expected:
        assert text in result.stderr, result.stderr
    assert 'sim_world is up' in result.stdout  # it got past the part before
    assert time.monotonic() - t0 < 60
    # every process the demo started was ended by it
    for pid_file in pid_dir.iterdir():
        pid = int(pid_file.read_text())
        wait_until(lambda pid=pid: not _alive(pid), 10.0, f'{pid_file.name} (pid {pid}) ended')


def test_sweep_tries_a_fresh_stack_before_it_gives_up_on_a_pose(tmp_path):
    """A stack that fails for the pose's first reachable trial is brought up again, once per
    --stack-attempts, each with logs of its own; then the sweep stops naming the part."""
    pid_dir = tmp_path / 'pids'
    pid_dir.mkdir()
    install = make_install(tmp_path, CRASHING)
    door_trials = INSTALL / 'atrv_trials' / 'lib' / 'atrv_trials' / 'door_trials'
    out = tmp_path / 'out'
    result = subprocess.run(
        [str(door_trials), 'sweep', '--door', 'human', '--install', str(install), '--out',
         str(out), '--startup-timeout-s', '4', '--stack-attempts', '2', '--no-plots'],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=120,
        env={**os.environ, 'STUB_PID_DIR': str(pid_dir)})
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'trying a fresh stack (attempt 2 of 2)' in result.stdout, result.stdout
    assert result.stdout.count('trying a fresh stack') == 1, result.stdout
    assert 'FAILED: arm_driver:' in result.stderr and 'cannot open CAN adapter' in result.stderr
    logs = sorted(d.name for d in (out / 'logs').iterdir())
    assert len(logs) == 2 and logs[1] == logs[0] + '-attempt2', logs
    for pid_file in pid_dir.iterdir():
        pid = int(pid_file.read_text())
        wait_until(lambda pid=pid: not _alive(pid), 10.0, f'{pid_file.name} (pid {pid}) ended')


def test_analyze_missing_bag_is_a_clear_error(tmp_path):
    door_trials = INSTALL / 'atrv_trials' / 'lib' / 'atrv_trials' / \
        'door_trials'
    result = subprocess.run([str(door_trials), 'analyze', str(tmp_path / 'nope.mcap')],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode != 0 and 'no such bag' in result.stderr


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (exited, not yet reaped by its parent) counts as ended
        return Path(f'/proc/{pid}/stat').read_text().split()[2] != 'Z'
    except OSError:
        return False


FAKE_BEHAVIOR = f"""#!{sys.executable}
# A stand-in door_opener speaking door_opener's ROS contract (phases, result, start).
import os, sys, rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger
open(os.environ['STUB_PID_DIR'] + '/door_opener', 'w').write(str(os.getpid()))
rclpy.init(args=sys.argv)
node = rclpy.create_node('door_opener')
outcome = os.environ['FAKE_OUTCOME']
latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
phase_pub = node.create_publisher(String, '/door_opening/phase', latched)
result_pub = node.create_publisher(DiagnosticStatus, '/door_opening/result', latched)
angle_pub = node.create_publisher(Float64, '/door_opening/door_angle', 10)
phase_pub.publish(String(data='idle'))
drive_ticks = int(os.environ.get('FAKE_DRIVE_TICKS', '10'))
script = (['approach', 'position_arm', 'grasp', 'disengage'] + ['drive_away'] * drive_ticks
          + ['release', 'reengage', 'done' if outcome == 'success' else 'aborted'])
state = {{'i': None}}
def start(req, resp):
    if outcome == 'refuse':
        resp.success, resp.message = False, 'no plan: start pose cannot be reached: fake'
        return resp
    state['i'] = 0
    resp.success, resp.message = True, 'trial started: fake'
    return resp
def tick():
    i = state['i']
    if i is None or i >= len(script):
        return
    phase = script[i]
    if phase in ('done', 'aborted'):
        result_pub.publish(DiagnosticStatus(message=outcome, values=[
            KeyValue(key='outcome', value=outcome), KeyValue(key='theta3_0_rad', value='0.5236'),
            KeyValue(key='gamma_rad', value='0.0')]))
    phase_pub.publish(String(data=phase))
    angle_pub.publish(Float64(data=0.05 * max(0, i - 3)))
    state['i'] = i + 1
node.create_service(Trigger, '/door_opening/start', start)
node.create_timer(0.1, tick)
try:
    rclpy.spin(node)
except BaseException:
    pass
"""


RECORDER_LIB = Path('atrv_recorder') / 'lib' / 'atrv_recorder'
MANAGER_LIB = Path('atrv_bringup') / 'lib' / 'atrv_bringup'
DOOR_TRIALS = INSTALL / 'atrv_trials' / 'lib' / 'atrv_trials' / 'door_trials'


def make_contract_install(root: Path) -> Path:
    """Stand-ins for sim_world, the drivers, door_opener and trial_watchdog; the real
    trial_recorder and lifecycle manager."""
    install = make_install(root, STUB_NODE)
    for pkg, exe, text in (('atrv_base_bridge', 'base_bridge', STUB_NODE),
                           ('door_opening_behavior', 'door_opener', FAKE_BEHAVIOR),
                           ('atrv_bringup', 'trial_watchdog', STUB_NODE)):
        d = install / pkg / 'lib' / pkg
        d.mkdir(parents=True, exist_ok=True)
        (d / exe).write_text(text)
        (d / exe).chmod(0o755)
    for real in (RECORDER_LIB / 'trial_recorder', MANAGER_LIB / 'lifecycle_manager'):
        (install / real.parent).mkdir(parents=True, exist_ok=True)
        (install / real).symlink_to(INSTALL / real)
    return install


@pytest.mark.parametrize('outcome, status', [('success', 0), ('failure', 1)])
def test_demo_runs_a_trial_through_the_contract(tmp_path, outcome, status):
    """Whole demo path on stand-ins: progress, the real recorder's bag, analysis, exit code."""
    pid_dir = tmp_path / 'pids'
    pid_dir.mkdir()
    install = make_contract_install(tmp_path)
    result = subprocess.run(
        [str(DOOR_TRIALS), 'demo', '--install', str(install),
         '--out', str(tmp_path / 'out'), '--startup-timeout-s', '15',
         '--trial-timeout-s', '30'],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=180,
        env={**os.environ, 'STUB_PID_DIR': str(pid_dir), 'FAKE_OUTCOME': outcome})
    out = result.stdout
    assert result.returncode == status, out + result.stderr
    assert 'phase drive_away' in out, out  # progress was shown, with the door angle
    shown = [float(m) for m in re.findall(r'door +(-?\d+\.\d) deg', out)]
    assert shown and 0.0 < max(shown) <= math.degrees(0.05 * 14) + 0.1, out
    assert f'outcome: {outcome}' in out
    bag = Path(out.split('bag:', 1)[1].split()[0])
    plot = Path(out.split('plot:', 1)[1].split()[0])
    assert bag.is_file() and bag.parent == tmp_path / 'out'
    assert plot.read_bytes()[:4] == b'\x89PNG'
    assert f'| {outcome} |' in out
    for pid_file in pid_dir.iterdir():
        pid = int(pid_file.read_text())
        wait_until(lambda pid=pid: not _alive(pid), 10.0, f'{pid_file.name} (pid {pid}) ended')


def _children(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f'/proc/{pid}/task').iterdir():
        out |= {int(c) for c in (task / 'children').read_text().split()}
    return out


@pytest.mark.parametrize('command, sig', [
    (['demo'], signal.SIGINT), (['demo'], signal.SIGTERM),
    (['sweep', '--door', 'human'], signal.SIGINT),
], ids=['demo-SIGINT', 'demo-SIGTERM', 'sweep-SIGINT'])
def test_signal_mid_trial_stops_every_part(tmp_path, command, sig):
    """Ctrl-C (or a SIGTERM from a supervisor) to a running demo or sweep ends the stack it
    started, not just the CLI, and exits 130; the recorder closes the interrupted trial's bag."""
    pid_dir = tmp_path / 'pids'
    pid_dir.mkdir()
    install = make_contract_install(tmp_path)
    log = tmp_path / 'demo.out'
    with open(log, 'wb') as out:
        demo = subprocess.Popen(
            [str(DOOR_TRIALS), *command, '--install', str(install),
             '--out', str(tmp_path / 'out'), '--startup-timeout-s', '15'],
            cwd=REPO_ROOT, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env={**os.environ, 'STUB_PID_DIR': str(pid_dir), 'FAKE_OUTCOME': 'success',
                 'FAKE_DRIVE_TICKS': '100000'})
    parts: set[int] = set()
    leaked: list[int] = []
    try:
        wait_until(lambda: 'phase drive_away' in log.read_text(), 90.0, 'the trial driving')
        parts = _children(demo.pid)
        # sim_world, arm_driver, base_bridge, trial_recorder, door_opener, trial_watchdog,
        # lifecycle_manager
        assert len(parts) == 7, log.read_text()
        demo.send_signal(sig)
        status = demo.wait(timeout=60)
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait(timeout=10)
        leaked = [pid for pid in parts if _alive(pid)]
        for pid in leaked:   # the test started them (through the demo): end them by PID
            os.kill(pid, signal.SIGKILL)
    text = log.read_text()
    assert not leaked, f'pids {leaked} outlived the demo:\n{text}'
    assert status == 130, text
    assert 'interrupted' in text and 'the stack was stopped' in text, text
    bags = list((tmp_path / 'out').glob('*.mcap'))
    assert len(bags) == 1, text
    with open(bags[0], 'rb') as f:   # a finished file: summary and footer, no recovery needed
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count > 0


def test_a_refused_trial_exits_1_and_says_why(tmp_path):
    """door_opener refusing the start (here: no plan) is a trial that did not run, not a
    broken stack: exit 1 with door_opener's reason, and every part stopped."""
    pid_dir = tmp_path / 'pids'
    pid_dir.mkdir()
    install = make_contract_install(tmp_path)
    result = subprocess.run(
        [str(DOOR_TRIALS), 'demo', '--install', str(install),
         '--out', str(tmp_path / 'out'), '--startup-timeout-s', '15'],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=180,
        env={**os.environ, 'STUB_PID_DIR': str(pid_dir), 'FAKE_OUTCOME': 'refuse'})
    assert result.returncode == 1, result.stdout + result.stderr
    assert 'not run: door_opener refused the trial: no plan: start pose cannot be reached' \
        in result.stderr, result.stderr
    for pid_file in pid_dir.iterdir():
        pid = int(pid_file.read_text())
        wait_until(lambda pid=pid: not _alive(pid), 10.0, f'{pid_file.name} (pid {pid}) ended')
