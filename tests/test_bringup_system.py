"""The simulated stack brought up as bringup.yaml's sim variant says, the lifecycle drivers
through the lifecycle manager, on real processes (atrv_trials.trial_stack, what `door_trials
demo` runs).

- one trial from the paper's grasp pose (no approach, no homing) ends in success, the drivers
  having been configured and activated by ~/startup; ~/shutdown then leaves them unconfigured;
- a driver that cannot open its device fails ~/startup with a message naming it and
  `configure`, what was configured before it is cleaned up, and no node is left active;
- the manager started from a params file alone takes the variant's lifecycle nodes, and
  autostarts; an unknown variant stops it at start-up naming the parameter.
"""

from __future__ import annotations

import time
from dataclasses import replace

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.srv import GetState
from std_srvs.srv import Trigger

from atrv_bringup.description import load_bringup
from atrv_common.profiles import load_objects
from atrv_trials.trial_runner import TrialRunner
from atrv_trials.trial_stack import BRINGUP_VARIANT, SimStack, StackError, stack_parameters
from door_opening_behavior.approach import Pose2D
from door_opening_behavior.door_estimator import plan_trial
from door_opening_behavior.kinematics import load_robot
from rosharness import CONFIG, INSTALL, REPO_ROOT, wait_status, wait_until

pytestmark = pytest.mark.system

PARAMS_FILE = CONFIG / 'sim.yaml'


def _state(runner: TrialRunner, node: str) -> str | None:
    reply = runner.call_service(GetState, f'/{node}/get_state', GetState.Request(), 5.0,
                                resend_s=1.0)
    return None if reply is None else reply.current_state.label


def _stack(tmp_path, overrides, bringup=None) -> SimStack:
    params = stack_parameters(PARAMS_FILE, overrides, tmp_path / 'dev')
    return SimStack(log_dir=tmp_path / 'logs', params_file=PARAMS_FILE, overrides=params,
                    bringup=bringup, install=INSTALL, cwd=REPO_ROOT)


def test_the_described_stack_comes_up_through_the_manager_and_opens_the_door(tmp_path):
    profile = load_objects(CONFIG / 'doors.yaml')['human']
    plan = plan_trial(profile, load_robot(CONFIG / 'robot.yaml'), Pose2D(0.0, 0.0, 0.0),
                      None, None, speed_mps=1.0, accel_mps2=1.0)
    door = plan.grasp_pose.inverse()     # door pose in odom: the grasp pose is the spawn pose
    stack = _stack(tmp_path, {
        'door_opener': {'object_profile': 'human', 'door_x_m': door.x_m,
                        'door_y_m': door.y_m, 'door_yaw_rad': door.yaw_rad},
        # homing would pull the magnet off the plate
        'sim_world': {'start_mode': 'grasp', 'start_theta3_rad': plan.theta3_0_rad,
                      'start_gamma_rad': plan.gamma_rad, 'homed_at_start': True},
        'trial_recorder': {'output_dir': str(tmp_path / 'bags')}})
    lines: list[str] = []
    runner = None
    t0 = time.monotonic()
    try:
        runner = TrialRunner(stack.allocate())
        stack.start(runner.is_up, runner.startup, progress=lines.append)
        bringup = stack.parts()
        assert [n.name for n in bringup.all_nodes] == [
            'sim_world', 'arm_driver', 'base_bridge', 'trial_recorder', 'door_opener',
            'trial_watchdog', 'lifecycle_manager']
        assert set(stack.procs) == {n.name for n in bringup.all_nodes}
        assert 'lifecycle_manager: active: arm_driver, base_bridge' in lines, lines
        for node in bringup.lifecycle_nodes:
            assert _state(runner, node) == 'active', node
        # the drivers did not configure themselves (sim.yaml has them autostart on their own)
        manager_log = stack.procs['lifecycle_manager'].log()
        assert manager_log.index('arm_driver: configure ok') < \
            manager_log.index('base_bridge: configure ok') < \
            manager_log.index('arm_driver: activate ok') < \
            manager_log.index('base_bridge: activate ok'), manager_log
        t_up = time.monotonic()

        def started() -> bool:
            ok, message = runner.start_trial()
            assert ok or message.startswith('not ready'), message
            return ok
        wait_until(started, 30.0, 'door_opener accepting the trial', poll_s=0.2)
        wait_until(lambda: runner.result_stamp > t_up, 60.0, 'the trial result')
        values = {kv.key: kv.value for kv in runner.result.values}
        assert values['outcome'] == 'success', values

        reply = runner.call_service(Trigger, '/lifecycle_manager/shutdown', Trigger.Request(),
                                    60.0)
        assert reply is not None and reply.success, reply
        for node in bringup.lifecycle_nodes:
            assert _state(runner, node) == 'unconfigured', node
        print(f'bring-up {t_up - t0:.1f} s, trial {time.monotonic() - t_up:.1f} s')
    finally:
        if runner is not None:
            runner.close()
        stack.stop()


@pytest.mark.parametrize('driver, device_param, before', [
    ('arm_driver', 'can_channel', []),
    ('base_bridge', 'port', ['arm_driver']),
], ids=['arm_driver-first', 'base_bridge-after-arm_driver'])
def test_a_driver_that_cannot_open_its_device_fails_startup_naming_it(
        tmp_path, driver, device_param, before):
    missing = str(tmp_path / 'no-such-device')
    sim = load_bringup(BRINGUP_VARIANT)
    drivers_only = replace(sim, nodes=tuple(n for n in sim.nodes if n.name in (
        'sim_world', 'arm_driver', 'base_bridge')))
    stack = _stack(tmp_path, {driver: {device_param: missing}}, drivers_only)
    runner = None
    try:
        runner = TrialRunner(stack.allocate())
        with pytest.raises(StackError) as failed:
            stack.start(runner.is_up, runner.startup)
        error = failed.value
        assert error.part == driver, str(error)
        assert error.reason.startswith('configure failed'), error.reason
        assert missing in error.log_tail, error.log_tail      # the driver's own reason
        # the manager's own answer names the node and the transition, and what it undid
        log = stack.procs['lifecycle_manager'].log()
        assert f'{driver}: configure failed' in log, log
        for node in before:
            assert f'{node}: cleanup ok, unconfigured' in log, log
        for node in ('arm_driver', 'base_bridge'):
            assert _state(runner, node) == 'unconfigured', node
    finally:
        if runner is not None:
            runner.close()
        stack.stop()


def test_the_manager_takes_its_nodes_from_the_params_files_variant_and_autostarts(procs, probe):
    """`ros2 run atrv_bringup lifecycle_manager --params-file config/hardware.yaml`: the robot
    variant's lifecycle nodes, in order; with autostart and no driver running, startup fails
    naming the first one, and /diagnostics says so."""
    diag = probe.subscribe('/diagnostics', DiagnosticArray)
    manager = procs.start('atrv_bringup', 'lifecycle_manager',
                          params_file=CONFIG / 'hardware.yaml',
                          ros_args=['-p', 'autostart:=true', '-p', 'service_timeout_s:=0.5'])
    status = wait_status(diag, 'lifecycle_manager', lambda s: s.level == DiagnosticStatus.ERROR,
                         timeout_s=20.0)
    assert status.message.startswith(
        'startup failed: arm_driver: configure failed: get_state did not answer'), status.message
    assert {kv.key for kv in status.values} == {'arm_driver', 'base_bridge'}
    assert 'managing, in this order: arm_driver, base_bridge' in manager.log()
    assert manager.alive()


def test_the_manager_refuses_an_unknown_variant_naming_the_parameter(procs):
    manager = procs.start('atrv_bringup', 'lifecycle_manager',
                          params_file=CONFIG / 'hardware.yaml',
                          ros_args=['-p', 'bringup_variant:=moon'])
    wait_until(lambda: not manager.alive(), 20.0, 'the manager exiting')
    assert manager.popen.returncode == 2
    assert "parameter 'bringup_variant': unknown bring-up variant 'moon'" in manager.log()
