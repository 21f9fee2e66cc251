"""door_opener SIGKILLed mid-drive on the whole simulated stack (started at the grasp pose):
trial_watchdog latches /e_stop, the base stops, the arm driver keeps the magnet on, and the
watchdog's diagnostic names the phase door_opener was lost in."""

from __future__ import annotations

import math
import os
import signal
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from stack import FROM_GRASP, FROM_GRASP_NOT_READY, FullStack, placed_at_grasp, sample_speed_mps
from std_msgs.msg import Bool

from rosharness import latched_qos, wait_status

pytestmark = pytest.mark.system


def test_door_opener_killed_mid_drive_latches_e_stop_and_keeps_the_grasp(procs, probe, tmp_path):
    stack = FullStack(
        procs, probe, tmp_path, watchdog=True,
        door_opener={'object_profile': 'human', 'drive_speed_mps': 0.5,
                     'drive_accel_mps2': 0.7},
        extra=placed_at_grasp(math.radians(30.0), math.radians(60.0)),
    ).start()
    e_stop = probe.subscribe('/e_stop', Bool, latched_qos())
    diag = probe.subscribe('/diagnostics', DiagnosticArray)
    watching = wait_status(diag, 'trial_watchdog', lambda s: s.level == b'\x00',
                           timeout_s=15.0)
    assert watching.message.startswith('watching door_opener')

    ok, message = stack.call_start(FROM_GRASP, FROM_GRASP_NOT_READY)
    assert ok, message
    stack.wait_phase('drive_away', 20.0)
    stack.truth.wait_for(lambda m: sample_speed_mps(m) > 0.2, 10.0, 'the base driving away',
                         after=time.monotonic())
    door_opener = stack.proc['door_opener']
    assert not any(m.data for m in e_stop.since(0.0)), 'e-stop latched before the kill'
    t_kill = time.monotonic()
    os.kill(door_opener.pid, signal.SIGKILL)
    door_opener.popen.wait(timeout=5)

    t_stop, latched = e_stop.wait_for_stamped(lambda m: m.data, 5.0, '/e_stop latched',
                                              after=t_kill)
    tripped = wait_status(diag, 'trial_watchdog', lambda s: s.level == b'\x02',
                          after=t_kill)
    assert tripped.message == 'door_opener lost in phase drive_away; e-stop latched'
    values = {kv.key: kv.value for kv in tripped.values}
    assert values['lost_in_phase'] == 'drive_away' and values['tripped'] == 'True'
    log = stack.proc['trial_watchdog'].log()
    assert 'door_opener lost in phase drive_away; e-stop latched' in log, log

    t_rest = stack.wait_at_rest(5.0, after=t_kill, joints=())
    source = stack.source.wait_for(lambda m: m.data == 'e_stop', 5.0, 'base source e_stop',
                                   after=t_kill)
    assert source.data == 'e_stop'
    io = {kv.key: kv.value for kv in wait_status(
        diag, 'arm_driver: I/O bridge', after=time.monotonic()).values}
    assert io['magnet'] == 'True', io
    controller = wait_status(diag, 'arm_driver: controller', after=time.monotonic())
    assert controller.message == 'e-stop latched', controller.message
    print(f'door_opener SIGKILLed in drive_away: /e_stop latched after {t_stop - t_kill:.2f} s, '
          f'base at rest (ground truth) after {t_rest - t_kill:.2f} s, magnet on')
