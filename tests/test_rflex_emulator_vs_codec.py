"""RflexEmulator on a real pty, spoken to as a host would: raw bytes on the device path.

The host side uses the driver's codec (atrv_base_bridge.codec) to build and read packets; the
emulator parses with its own code. Both are pinned to the reference's example packet.
"""

import os
import threading
import time

import pytest

from atrv_base_bridge import codec
from atrv_base_bridge.codec import (
    AxisCommand,
    DioReport,
    JoystickState,
    MotorReport,
    StreamDecoder,
    SysStatus,
)
from atrv_base_bridge.controller import BaseController, ControllerConfig
from atrv_base_bridge.conversions import RflexScale
from atrv_base_bridge.link import RflexLink
from atrv_base_bridge.mux import AUTONOMY, MuxConfig
from atrv_common.waiting import wait_until
from atrv_sim.plant import KinematicBase
from atrv_sim.pty_device import PtyDevice
from atrv_sim.rflex_emulator import RflexEmulator, RflexEmulatorConfig

REFERENCE_EXAMPLE = bytes.fromhex(
    '1b 02 02 00 07 0e 00 00 00 b1 5d 00 00 f8 4f 00 00 75 30 01 14 1b 03')


class RecordingPlant:
    """A BasePlant whose odometry the test sets and whose drive calls it sees."""

    def __init__(self):
        self.lock = threading.Lock()
        self.v = self.w = 0.0
        self.distance_m = self.bearing_rad = 0.0

    def drive(self, v_mps, w_radps):
        with self.lock:
            self.v, self.w = v_mps, w_radps

    def wheel_odometry(self):
        with self.lock:
            return self.distance_m, self.bearing_rad

    def bumpers(self):
        return 0


class Host:
    """The driver's end of the pty."""

    def __init__(self, path):
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        self.decoder = StreamDecoder()
        self.received = []

    def send(self, packet_or_bytes):
        data = packet_or_bytes if isinstance(packet_or_bytes, bytes) else codec.encode_packet(
            packet_or_bytes)
        os.write(self.fd, data)

    def poll(self):
        try:
            while True:
                chunk = os.read(self.fd, 4096)
                if not chunk:
                    break
                self.received += [(time.monotonic(), codec.parse_from_base(p))
                                  for p in self.decoder.feed(chunk)]
        except (BlockingIOError, OSError):
            pass
        return self.received

    def wait_for(self, predicate, timeout_s, what):
        return wait_until(lambda: [m for _, m in self.poll() if predicate(m)], timeout_s, what)

    def close(self):
        os.close(self.fd)


@pytest.fixture
def rig(tmp_path):
    device = PtyDevice(tmp_path / 'rflex')
    plant = RecordingPlant()
    commands = []
    config = RflexEmulatorConfig(distance_units_per_m=90810.0, angle_units_per_rad=37000.0,
                                 command_timeout_s=0.3)
    emu = RflexEmulator(device, plant, config,
                        on_command=lambda t, v, w: commands.append((t, v, w)))
    emu.start()
    host = Host(tmp_path / 'rflex')
    yield emu, plant, host, commands
    host.close()
    emu.stop()
    device.close()


def test_reference_example_sets_half_a_metre_per_second(rig):
    emu, plant, host, commands = rig
    host.send(codec.brake(False))
    host.send(REFERENCE_EXAMPLE)
    wait_until(lambda: emu.snapshot()['target_v_mps'] == pytest.approx(0.5), 2.0, 'target')
    host.send(codec.axis_set_dir(AxisCommand(1, 0, 0, 0, True)))
    wait_until(lambda: commands, 2.0, 'on_command')
    t0 = time.monotonic()
    wait_until(lambda: plant.v > 0.1, 2.0, 'the plant ramps up')
    with plant.lock:
        v = plant.v
    assert v <= 0.7 * (time.monotonic() - t0 + 0.3) + 1e-6  # never faster than the ramp
    assert commands[-1][1:] == pytest.approx((0.5, 0.0))


def test_brake_on_holds_the_base(rig):
    emu, plant, host, _ = rig
    host.send(REFERENCE_EXAMPLE)  # brake is on at power-up
    wait_until(lambda: emu.snapshot()['axis_commands'] == 1, 2.0, 'command parsed')
    time.sleep(0.1)  # observation window: some firmware cycles, the plant still told zero
    assert plant.v == 0.0 and emu.snapshot()['brake_on'] is True


def test_reports_at_requested_period_translation_first(rig):
    emu, plant, host, _ = rig
    with plant.lock:
        plant.distance_m, plant.bearing_rad = 1.5, -0.25
    host.send(codec.report_request(50000, 3))
    host.wait_for(lambda m: isinstance(m, MotorReport), 2.0, 'reports')
    wait_until(lambda: len([m for _, m in host.poll() if isinstance(m, MotorReport)]) >= 20,
               3.0, 'ten report periods')
    host.send(codec.report_request(0, 0))
    wait_until(lambda: emu.snapshot()['report_period_us'] == 0, 2.0, 'reports switched off')
    reports = [(t, m) for t, m in host.poll() if isinstance(m, MotorReport)]
    assert reports[0][1].axis == 0 and reports[1][1].axis == 1
    assert reports[0][1].position == round(1.5 * 90810)
    assert reports[1][1].position == round(-0.25 * 37000)
    periods = [b[0] - a[0] for a, b in zip(reports[::2], reports[2::2])]
    assert 0.03 < sum(periods) / len(periods) < 0.08
    # reports stop after 0/0: what was sent before it is read above, nothing comes after
    count = len(host.poll())
    time.sleep(0.2)  # observation window: four report periods
    assert len(host.poll()) == count


def test_status_reply_has_battery_and_brake(rig):
    emu, _, host, _ = rig
    host.send(codec.sys_status_poll())
    (status,) = host.wait_for(lambda m: isinstance(m, SysStatus), 2.0, 'status')
    assert status.brake_on is True
    assert status.volts_raw == round((26.4 - 1.2) * 100)
    host.send(codec.brake(False))
    host.send(codec.sys_status_poll())
    host.wait_for(lambda m: isinstance(m, SysStatus) and not m.brake_on, 2.0, 'brake off')


def test_own_failsafe_stops_when_commands_cease(rig):
    emu, plant, host, _ = rig
    host.send(codec.brake(False))
    host.send(REFERENCE_EXAMPLE)
    stopped_sending = time.monotonic()
    wait_until(lambda: plant.v > 0.05, 2.0, 'moving')
    wait_until(lambda: emu.snapshot()['failsafe_stops'] == 1, 2.0, 'failsafe')
    assert 0.25 < time.monotonic() - stopped_sending < 0.6
    wait_until(lambda: plant.v == 0.0, 2.0, 'ramped down to zero')


def test_garbage_from_host_is_counted_and_sync_recovers(rig):
    emu, _, host, _ = rig
    bad = bytearray(REFERENCE_EXAMPLE)
    bad[-3] ^= 1
    host.send(b'\x1b\x02\x02\x00\x07' + b'\x1b\x09' + bytes(bad) + b'\xff\x1b' + REFERENCE_EXAMPLE)
    wait_until(lambda: emu.snapshot()['axis_commands'] == 1, 2.0, 'the good packet')
    stats = emu.snapshot()
    assert stats['checksum_errors'] == 1 and stats['framing_errors'] >= 1


def test_faults_garbage_drop_replies_close_reopen(rig, tmp_path):
    emu, _, host, _ = rig
    emu.inject_garbage(b'\x1b\x02\x00garbage')
    host.send(codec.sys_status_poll())
    host.wait_for(lambda m: isinstance(m, SysStatus), 2.0, 'status after garbage')
    assert host.decoder.stats.framing_errors + host.decoder.stats.bytes_discarded > 0

    emu.set_drop_replies(True)
    host.poll()
    n = len(host.received)
    host.send(codec.sys_status_poll())
    wait_until(lambda: emu.snapshot()['replies_dropped'] >= 1, 2.0, 'the reply dropped')
    assert len(host.poll()) == n
    emu.set_drop_replies(False)

    emu.close_port()
    assert not (tmp_path / 'rflex').exists()
    assert emu.snapshot()['port_open'] is False
    emu.reopen_port()
    host2 = Host(tmp_path / 'rflex')
    try:
        host2.send(codec.sys_status_poll())
        host2.wait_for(lambda m: isinstance(m, SysStatus), 2.0, 'status on the new port')
    finally:
        host2.close()


def test_joystick_override_drives_and_host_moves_are_ignored(rig):
    """The reference: button bit 0 set -> the joystick drives, host commands ignored."""
    emu, plant, host, _ = rig
    host.send(codec.brake(False))
    host.send(codec.joystick_poll())
    host.wait_for(lambda m: isinstance(m, JoystickState) and m.buttons == 0, 2.0,
                  'joystick at rest')
    emu.set_joystick(True, forward=0.4)
    host.send(codec.joystick_poll())
    state = host.wait_for(lambda m: isinstance(m, JoystickState) and m.buttons & 1, 2.0,
                          'override button')[-1]
    assert (state.x, state.y) == (0, 400)
    wait_until(lambda: plant.v > 0.15, 2.0, 'the joystick driving')    # 0.4 x 0.5 m/s
    host.send(REFERENCE_EXAMPLE)                                       # the host says 0.5
    wait_until(lambda: emu.snapshot()['axis_commands_ignored'] == 1, 2.0, 'ignored')
    assert emu.snapshot()['target_v_mps'] == pytest.approx(0.2)
    emu.set_joystick(False)
    wait_until(lambda: plant.v == 0.0, 2.0, 'stopped when let go')


@pytest.mark.parametrize('stops', [True, False])
def test_brake_stops_a_moving_base_or_only_disables_the_drive(tmp_path, stops):
    device = PtyDevice(tmp_path / 'rflex')
    plant = RecordingPlant()
    emu = RflexEmulator(device, plant, RflexEmulatorConfig(
        distance_units_per_m=90810.0, command_timeout_s=5.0, brake_stops_motion=stops,
        coast_decel_mps2=0.5))
    emu.start()
    host = Host(tmp_path / 'rflex')
    try:
        host.send(codec.brake(False))
        host.send(REFERENCE_EXAMPLE)      # 0.5 m/s at 0.7 m/s^2
        wait_until(lambda: plant.v > 0.45, 3.0, 'at speed')
        host.send(codec.brake(True))
        wait_until(lambda: emu.snapshot()['brake_on'], 2.0, 'brake on')
        host.send(REFERENCE_EXAMPLE)      # the brake wins over a move command
        braked = time.monotonic()
        if stops:
            wait_until(lambda: plant.v == 0.0, 0.2, 'stopped by the brake')
        else:
            time.sleep(0.2)               # observation window: coasting, not stopped
            assert 0.2 < plant.v < 0.5
            wait_until(lambda: plant.v == 0.0, 2.0, 'rolled out')
            assert time.monotonic() - braked > 0.6   # 0.5 m/s at 0.5 m/s^2: about 1 s
    finally:
        host.close()
        emu.stop()
        device.close()


def test_bumpers_reported_over_dio_and_updated_when_they_change(rig):
    emu, plant, host, _ = rig
    host.send(codec.dio_reports_request(100000))
    host.wait_for(lambda m: isinstance(m, DioReport) and m.address == 0x40 and m.state == 0,
                  2.0, 'bumper report, nothing pressed')
    emu.set_bumpers(1)
    (update,) = host.wait_for(lambda m: isinstance(m, DioReport) and m.update, 2.0,
                              'DIO_UPDATE on the change')
    assert update.state == 1
    host.wait_for(lambda m: isinstance(m, DioReport) and not m.update and m.state == 1, 2.0,
                  'the periodic report says pressed too')
    assert emu.snapshot()['bumpers'] == 1


class _Stepper:
    """Steps a KinematicBase at 200 Hz and, on the same thread as the node's timers would,
    offers `v_mps` from autonomy and ticks the controller at 20 Hz; `e_stop` is applied there."""

    def __init__(self, plant, controller):
        self.plant, self.controller = plant, controller
        self.v_mps = 0.0
        self.e_stop = False
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        last = next_tick = time.monotonic()
        e_stopped = False
        while not self.stop.wait(0.005):
            now = time.monotonic()
            self.plant.step(now - last)
            last = now
            if self.e_stop != e_stopped:
                e_stopped = self.e_stop
                self.controller.set_e_stop(e_stopped)
            if now >= next_tick:
                self.controller.command(AUTONOMY, self.v_mps, 0.0)
                self.controller.tick()
                next_tick += 0.05

    def close(self):
        self.stop.set()
        self.thread.join(2.0)


@pytest.mark.parametrize('stops', [True, False])
def test_bridge_e_stop_ramps_the_base_down_then_brakes_whatever_the_brake_does(tmp_path, stops):
    """The controller (over RflexLink) and the emulator on a pty: an e-stop at 1 m/s stops the
    base at the e-stop deceleration and the brake comes only once it is still, so whether the
    brake stops or only lets the base coast makes no difference."""
    scale = RflexScale(143214.0, 37781.0)
    device = PtyDevice(tmp_path / 'rflex')
    plant = KinematicBase()
    emu = RflexEmulator(device, plant, RflexEmulatorConfig(brake_stops_motion=stops,
                                                           coast_decel_mps2=0.3))
    config = ControllerConfig(scale=scale, mux=MuxConfig(max_speed_mps=1.0, max_accel_mps2=1.0),
                              e_stop_decel_mps2=2.0)
    controller = BaseController(config)
    link = RflexLink(str(tmp_path / 'rflex'), on_packet=controller.on_packet,
                     on_connect=controller.on_connect)
    controller.attach(link)
    emu.start()
    link.open()
    controller.activate()
    stepper = _Stepper(plant, controller)
    try:
        wait_until(lambda: not emu.snapshot()['brake_on'], 2.0, 'brake released')
        stepper.v_mps = 1.0
        wait_until(lambda: emu.snapshot()['applied_v_mps'] > 0.99, 3.0, 'at 1 m/s')
        at_stop = plant.wheel_odometry()[0]
        t0 = time.monotonic()
        stepper.e_stop = True
        wait_until(lambda: emu.snapshot()['brake_on'], 3.0, 'the brake, once stopped')
        brake_s = time.monotonic() - t0
        assert emu.snapshot()['applied_v_mps'] == 0.0 and controller.stop_record.brake_reason \
            == 'stopped'
        travelled = plant.wheel_odometry()[0] - at_stop
        assert travelled < 0.25 + 0.1        # 1 m/s at 2 m/s^2: 0.25 m (+ a report's delay)
        assert 0.4 < brake_s < 1.0           # 0.5 s ramp, then a still report
    finally:
        stepper.close()
        link.close()
        emu.stop()
        device.close()
