"""door_opener (a real process) hears /arm/gripper/attached and aborts on a lost grasp.

The drivers are the stand-ins of door_opener_standins (their real ROS interface, offered by the
test process), plus a stand-in grasp-contact sensor publishing /arm/gripper/attached latched, as
arm_driver does: true while the magnet is on and the plate has not slipped off. The full stack
(sim_world's MuJoCo breakaway) is tests/test_weak_magnet.py; this one pins the node's wiring:
the subscription and its QoS, the abort reason, and a second trial after a first one.
"""

from __future__ import annotations

import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from door_opener_standins import StandInDrivers, near_grasp, opener_params_file, start
from nav_msgs.msg import Odometry
from std_msgs.msg import Bool, String

from door_opening_behavior.conversions import status_values
from rosharness import latched_qos, wait_until

pytestmark = pytest.mark.system



class GraspSensor:
    """Publishes what a contact sensor on the magnet face would read."""

    def __init__(self, node, drivers: StandInDrivers) -> None:
        self.drivers = drivers
        self.slipped = False
        self.pub = node.create_publisher(Bool, '/arm/gripper/attached', latched_qos())
        node.create_timer(0.01, self._publish)

    def _publish(self) -> None:
        with self.drivers.lock:
            attached = self.drivers.magnet and not self.slipped
        self.pub.publish(Bool(data=attached))


def bring_up(procs, probe, tmp_path, **overrides):
    pose, _ = near_grasp()
    drivers = StandInDrivers(probe.node, pose.x_m, pose.y_m, pose.yaw_rad)
    sensor = GraspSensor(probe.node, drivers)
    procs.start('door_opening_behavior', 'door_opener', params_file=opener_params_file(
        tmp_path, approach_speed_mps=1.0, **overrides))
    phases = probe.subscribe('/door_opening/phase', String, latched_qos())
    results = probe.subscribe('/door_opening/result', DiagnosticStatus, latched_qos())
    phases.wait_for(lambda m: m.data == 'idle', 20.0, 'phase idle')
    return drivers, sensor, pose, phases, results


def test_grasp_lost_in_drive_away_aborts_after_a_successful_trial(procs, probe, tmp_path):
    drivers, sensor, pose, phases, results = bring_up(procs, probe, tmp_path,
                                                      drive_speed_mps=0.5,
                                                      drive_accel_mps2=0.7)
    # 1: the sensor holds throughout: success, and no blind-spot note (the sensor was heard).
    t0 = time.monotonic()
    start(probe)
    kv = status_values(results.wait_for(lambda m: True, 40.0, 'first result', after=t0))
    assert kv['outcome'] == 'success', kv
    assert 'no grasp sensor' not in kv['notes'], kv

    # 2: the plate slips off the magnet mid drive-away; nothing else betrays it. The stand-in
    # base is put back at the start pose, and the trial starts once /odom says so (a start on
    # the old odometry would plan its approach from where the first drive ended).
    odom = probe.subscribe('/odom', Odometry)
    with drivers.lock:
        drivers.x, drivers.y, drivers.yaw = pose.x_m, pose.y_m, pose.yaw_rad
    t_moved = time.monotonic()
    for _ in range(3):
        t_moved = odom.wait_for_stamped(
            lambda m: abs(m.pose.pose.position.x - pose.x_m) < 1e-3
            and abs(m.pose.pose.position.y - pose.y_m) < 1e-3,
            5.0, '/odom at the start pose again', after=t_moved + 1e-6)[0]
    t1 = time.monotonic()
    start(probe)
    phases.wait_for(lambda m: m.data == 'drive_away', 30.0, 'drive_away', after=t1)
    wait_until(lambda: drivers.v > 0.1, 5.0, 'base driving away')
    sensor.slipped = True
    t_lost = time.monotonic()
    phases.wait_for(lambda m: m.data == 'aborted', 1.0, 'aborted', after=t_lost)
    kv = status_values(results.wait_for(lambda m: True, 20.0, 'second result', after=t_lost))
    assert kv['outcome'] == 'aborted' and kv['aborted_in'] == 'drive_away', kv
    assert 'grasp lost (breakaway)' in kv['reason'], kv
    assert kv['time_to_success_s'] == ''
    assert drivers.nonzero_after(t_lost + 0.2) == [], 'base commanded after the grasp was lost'
    assert drivers.last_cmd() == (0.0, 0.0)
    assert drivers.clutch_engaged and not drivers.magnet
