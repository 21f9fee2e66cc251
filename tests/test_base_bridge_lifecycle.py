"""base_bridge lifecycle through /base_bridge/change_state: bad parameters, missing device,
configure / activate / deactivate against the emulator. Real processes, ROS only."""

from __future__ import annotations

import threading
import time

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from sensor_msgs.msg import JointState

from rosharness import CONFIG, wait_until

pytestmark = pytest.mark.system


def change(probe, transition_id: int) -> bool:
    req = ChangeState.Request()
    req.transition = Transition(id=transition_id)
    return probe.call('/base_bridge/change_state', ChangeState, req, timeout_s=10).success


def state(probe) -> int:
    return probe.call('/base_bridge/get_state', GetState, timeout_s=10).current_state.id


def bridge_status(msg):
    for st in msg.status:
        if st.name == 'base_bridge: rflex':
            return st.level[0], st.message, {kv.key: kv.value for kv in st.values}
    return None


def test_invalid_params_file_fails_configure_naming_the_parameter(procs, probe, tmp_path):
    sim = yaml.safe_load((CONFIG / 'sim.yaml').read_text())['base_bridge']
    sim['ros__parameters'].update(port=str(tmp_path / 'rflex'), max_speed_mps=7.5)
    params = tmp_path / 'bad.yaml'
    params.write_text(yaml.safe_dump({'base_bridge': sim}))
    proc = procs.start('atrv_base_bridge', 'base_bridge', params_file=params)
    diag = probe.subscribe('/diagnostics', DiagnosticArray)
    msg = diag.wait_for(lambda m: bridge_status(m) is not None and bridge_status(m)[0] == 2,
                        20.0, 'an ERROR from base_bridge')
    level, message, values = bridge_status(msg)
    assert "parameter 'max_speed_mps'" in message and '3.0' in message, message
    assert state(probe) == State.PRIMARY_STATE_UNCONFIGURED
    assert not change(probe, Transition.TRANSITION_CONFIGURE)
    assert state(probe) == State.PRIMARY_STATE_UNCONFIGURED
    assert proc.alive()
    wait_until(lambda: 'max_speed_mps' in proc.log(), 5.0, 'the reason in the log')


def test_missing_device_then_configure_activate_deactivate(procs, probe, tmp_path):
    port = tmp_path / 'rflex'
    bridge = procs.start('atrv_base_bridge', 'base_bridge', params_file=CONFIG / 'sim.yaml',
                         ros_args=['-p', f'port:={port}', '-p', 'autostart:=false'])
    probe.wait_for_service('/base_bridge/change_state', ChangeState, timeout_s=20)
    diag = probe.subscribe('/diagnostics', DiagnosticArray)
    t0 = time.monotonic()
    assert not change(probe, Transition.TRANSITION_CONFIGURE), 'no device: configure fails'
    msg = diag.wait_for(lambda m: bridge_status(m) is not None and bridge_status(m)[0] == 2,
                        5.0, 'configure failure in /diagnostics', after=t0)
    assert "parameter 'port'" in bridge_status(msg)[1] and str(port) in bridge_status(msg)[1]

    procs.start('atrv_sim', 'rflex_emulator', params_file=CONFIG / 'sim.yaml',
                ros_args=['-p', f'device_dir:={tmp_path}'])
    wait_until(port.is_symlink, 20.0, 'the emulated device')
    setpoint = probe.subscribe('/sim/rflex/setpoint', JointState)
    emu_diag = probe.subscribe('/diagnostics', DiagnosticArray)
    assert change(probe, Transition.TRANSITION_CONFIGURE)
    assert state(probe) == State.PRIMARY_STATE_INACTIVE

    cmd = probe.publisher('/cmd_vel', Twist)
    wait_until(lambda: cmd.get_subscription_count() >= 1, 10.0, 'the bridge subscribed')
    drive = Twist()
    drive.linear.x = 0.2
    stop = threading.Event()

    def keep_publishing() -> None:
        while not stop.wait(0.05):
            cmd.publish(drive)

    def emulator_stats(m):
        for st in m.status:
            if st.name == 'rflex_emulator':
                return {kv.key: kv.value for kv in st.values}
        return None

    publisher = threading.Thread(target=keep_publishing, daemon=True)
    publisher.start()
    try:
        # inactive: commands arrive but nothing reaches the controller
        t_inactive = time.monotonic()
        msg = emu_diag.wait_for(lambda m: emulator_stats(m) is not None, 5.0,
                                'emulator stats', after=t_inactive + 0.5)
        assert float(emulator_stats(msg)['target_v_mps']) == 0.0
        assert emulator_stats(msg)['brake_on'] == 'True'

        assert change(probe, Transition.TRANSITION_ACTIVATE)
        t_active = time.monotonic()
        setpoint.wait_for(lambda m: m.velocity[0] > 0.05, 5.0, 'driving once active',
                          after=t_active)

        t_deact = time.monotonic()
        assert change(probe, Transition.TRANSITION_DEACTIVATE)
        setpoint.wait_for(lambda m: m.velocity[0] == 0.0, 2.0, 'zero on deactivate',
                          after=t_deact)
        msg = emu_diag.wait_for(lambda m: (emulator_stats(m) or {}).get('brake_on') == 'True',
                                5.0, 'brake set after deactivate', after=t_deact)
        assert float(emulator_stats(msg)['target_v_mps']) == 0.0, 'still stopped'
        assert all(m.velocity[0] == 0.0 for m in setpoint.since(t_deact + 0.05))
    finally:
        stop.set()
        publisher.join(timeout=2.0)
    assert change(probe, Transition.TRANSITION_CLEANUP)
    assert state(probe) == State.PRIMARY_STATE_UNCONFIGURED
    assert bridge.alive()
