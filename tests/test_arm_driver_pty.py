"""The driver's transports against the emulators on real ptys (python-can slcan, pyserial).

No ROS here: PowerCubeBus and FirmataLink from clutch_arm_driver talk to the atrv_sim
emulators exactly as they would to the hardware, through the device paths only.
"""

import dataclasses
import os
import threading
import time

import pytest
import yaml

from atrv_common.params import validate
from atrv_sim.arm_wiring import load_arm_wiring
from atrv_sim.firmata_emulator import FirmataEmulator
from atrv_sim.plant import KinematicArm
from atrv_sim.powercube_emulator import (
    PowerCubeEmulator,
    PowerCubeEmulatorConfig,
    PowerCubeModuleConfig,
)
from atrv_sim.pty_device import PtyDevice
from atrv_sim.slcan_adapter import SlcanAdapter
from clutch_arm_driver.arm_controller import ArmController, ClutchState, CommandRefused
from clutch_arm_driver.driver_config import PARAM_SPECS, build_config
from clutch_arm_driver.firmata_link import FirmataLink, FirmataSetup
from clutch_arm_driver.module_check import ConfigFlag
from clutch_arm_driver.powercube_bus import BusConfig, PowerCubeBus, PowerCubeBusError
from clutch_arm_driver.powercube_codec import (
    Param,
    PowerCubeDeviceStateError,
    PowerCubeTimeout,
    StateFlag,
)
from rosharness import CONFIG, wait_until

# The arm as sim.yaml's arm_driver section wires it.
WIRING = load_arm_wiring(CONFIG / 'sim.yaml')
JOINTS = list(WIRING.joint_names)
BASE_ID, WRIST_ID, PITCH_ID = WIRING.module_ids
BASE_PIN, WRIST_PIN = WIRING.solenoid_pins
BASE_LOCK, WRIST_LOCK = WIRING.lock_sensor_pins
MAGNET = WIRING.magnet_pin
GRASP = WIRING.grasp_sensor_pin
DRIVER = build_config(validate(PARAM_SPECS, yaml.safe_load((CONFIG / 'sim.yaml').read_text())[
    'arm_driver']['ros__parameters']))
QUICK_BOOT_S = 0.2       # the board's boot after a reset, short where it is not the subject
FAST_SETUP = FirmataSetup(firmware_timeout_s=3.0, query_interval_s=1.0, confirm_timeout_s=0.3,
                          attempts=3)


@pytest.fixture
def sim(request, tmp_path):
    """The emulated arm; `@pytest.mark.parametrize('sim', [{...}], indirect=True)` sets the
    board's `boot_s` and per-joint module settings (`modules`: joint -> field overrides)."""
    opts = getattr(request, 'param', {})
    plant = KinematicArm(JOINTS, clutched_joints=list(WIRING.clutched_joints))
    can_dev, io_dev = PtyDevice(tmp_path / 'can0'), PtyDevice(tmp_path / 'firmata')
    adapter = SlcanAdapter(can_dev)
    overrides = opts.get('modules', {})
    cubes = PowerCubeEmulator(adapter, plant, PowerCubeEmulatorConfig(tuple(
        PowerCubeModuleConfig(m, j, start_angle_rad=0.1, **overrides.get(j, {}))
        for m, j in zip(WIRING.module_ids, WIRING.joint_names)), bitrate=WIRING.can_bitrate))
    board = FirmataEmulator(io_dev, plant, WIRING.firmata_config(opts.get('boot_s',
                                                                          QUICK_BOOT_S)))
    stop = threading.Event()

    def stepper():
        while not stop.wait(0.005):
            plant.step(0.005)
    threads = [threading.Thread(target=stepper, daemon=True)]
    for part in (adapter, cubes, board):
        part.start()
    threads[0].start()
    yield {'plant': plant, 'cubes': cubes, 'board': board, 'io_dev': io_dev, 'dir': tmp_path,
           'adapter': adapter}
    stop.set()
    threads[0].join(timeout=1)
    for part in (board, cubes, adapter):
        part.stop()
    can_dev.close()
    io_dev.close()


@pytest.fixture
def bus(sim):
    b = PowerCubeBus(BusConfig(interface='slcan', channel=str(sim['dir'] / 'can0'),
                               reply_timeout_s=0.05, retries=2))
    b.open()
    yield b
    b.close()
    b.close()  # idempotent


def test_an_unplugged_adapter_is_reopened_when_it_is_back(sim, bus):
    assert bus.get(BASE_ID, Param.ACT_POS) == pytest.approx(0.1)
    fds = len(os.listdir('/proc/self/fd'))
    sim['adapter'].unplug()
    wait_until(lambda: not bus.link_up, 2, 'the bus dropping the vanished interface')
    with pytest.raises(PowerCubeBusError, match='reopening'):
        bus.get(BASE_ID, Param.ACT_POS)
    assert bus.is_open and bus.stats.link_losses == 1 and bus.stats.reconnects == 0
    sim['adapter'].plug_in()        # a fresh adapter: powered up closed, no bit rate
    wait_until(lambda: bus.link_up, 5, 'the bus reopening the interface')
    assert bus.get(BASE_ID, Param.ACT_POS) == pytest.approx(0.1)
    assert bus.stats.reconnects == 1 and bus.stats.link_losses == 1
    assert sim['adapter'].bitrate == WIRING.can_bitrate and sim['adapter'].is_channel_open
    assert len(os.listdir('/proc/self/fd')) <= fds   # the dead port was closed, not leaked


def test_discovery_asks_a_late_module_again_within_its_window(sim, bus):
    """A module that answers only after a while (still booting, or the host busy) is found
    when the window covers it and reported missing when it does not."""
    sim['cubes'].set_silent(WRIST_ID, True)
    assert bus.discover(WIRING.module_ids, timeout_s=0.05) == {
        BASE_ID: 0x3518, PITCH_ID: 0x3518}
    # the module comes up 0.3 s into a 3 s window: the device's own timing, not a test wait
    late = threading.Timer(0.3, sim['cubes'].set_silent, (WRIST_ID, False))
    late.start()
    try:
        t0 = time.monotonic()
        found = bus.discover(WIRING.module_ids, timeout_s=0.05, window_s=3.0)
        took_s = time.monotonic() - t0
    finally:
        late.cancel()
    assert found == {module: 0x3518 for module in WIRING.module_ids}
    assert 0.25 < took_s < 2.5, took_s       # waited for it, and stopped once it answered


def test_discovery_start_up_and_homing(sim, bus):
    assert bus.discover([*WIRING.module_ids, 5], timeout_s=0.05) == {
        module: 0x3518 for module in WIRING.module_ids}
    info = bus.read_info(WRIST_ID)
    assert info.gear_ratio == pytest.approx(160.0) and not info.state.homed
    bus.home(WRIST_ID)
    wait_until(lambda: bus.state(WRIST_ID).has(StateFlag.HOME_OK), 5, 'HOME_OK')
    assert bus.get(WRIST_ID, Param.ACT_POS) == pytest.approx(0.0)
    bus.ramp_move(WRIST_ID, 0.2, 0.8, 2.0)
    wait_until(lambda: abs(sim['plant'].motor['wrist_yaw_joint'] - 0.2) < 1e-6, 5, 'ramp')
    wait_until(lambda: bus.poll([WRIST_ID])[WRIST_ID].ramp_end, 2, 'RAMP_END in the short state')
    polled = bus.poll([BASE_ID, WRIST_ID, PITCH_ID])[WRIST_ID]
    assert polled.position_rad == pytest.approx(0.2, abs=1e-6) and not polled.moving
    assert bus.module_stats[WRIST_ID].replies >= 5


def test_silent_module_times_out_after_bounded_retries(sim, bus):
    sim['cubes'].set_silent(PITCH_ID, True)
    t0 = time.monotonic()
    with pytest.raises(PowerCubeTimeout, match='3 attempts'):
        bus.get(PITCH_ID, Param.CUBE_STATE)
    assert time.monotonic() - t0 < 1.0
    assert bus.module_stats[PITCH_ID].timeouts == 3 and bus.module_stats[PITCH_ID].retries == 2
    polled = bus.poll([BASE_ID, PITCH_ID])
    assert isinstance(polled[PITCH_ID], PowerCubeTimeout) and polled[BASE_ID].position_rad == \
        pytest.approx(0.1)


def test_garbage_on_the_bus_is_counted_and_the_bus_keeps_working(sim, bus):
    for seed in range(5):
        sim['cubes'].inject_garbage(seed=seed)
    wait_until(lambda: bus.stats.garbage_lines + bus.stats.malformed_frames
               + bus.stats.foreign_frames >= 5, 5, 'garbage counted')
    assert bus.get(BASE_ID, Param.DEF_VERSION) == 0x3518


def firmata_link(sim, input_pins=(BASE_LOCK, WRIST_LOCK, GRASP), setup=FAST_SETUP):
    return FirmataLink(str(sim['dir'] / 'firmata'), output_pins=[BASE_PIN, WRIST_PIN, MAGNET],
                       input_pins=list(input_pins), setup=setup)


def test_firmata_link_pins_and_reconnect(sim):
    link = firmata_link(sim)
    link.open()
    try:
        assert link.wait_ready(link.setup_timeout_s), link.status()
        assert link.query_firmware(2.0).name == 'StandardFirmata.ino'
        assert link.digital_read(BASE_LOCK) is True
        link.digital_write(BASE_PIN, True)
        wait_until(lambda: link.digital_read(BASE_LOCK) is False, 2, 'base pin retracted')
        assert link.digital_read(WRIST_LOCK) is True
        sim['board'].inject_garbage()
        link.digital_write(MAGNET, True)
        wait_until(lambda: sim['plant'].magnet_on, 2, 'magnet on')
        wait_until(lambda: link.decoder.discarded_bytes > 0, 2, 'garbage counted')
        # the board vanishes and comes back: the link reconnects and restores its outputs
        sim['io_dev'].close()
        wait_until(lambda: not link.connected, 3, 'link notices the unplug')
        sim['plant'].set_magnet(False)
        sim['io_dev'].reopen()
        # the outputs are restored during the set-up, ready follows once every pin reported
        wait_until(lambda: link.ready and sim['plant'].magnet_on, 5, 'outputs restored, ready')
        assert link.connected and sim['board'].stats['resets'] == 3   # power-up, 2 opens
        with pytest.raises(ValueError):
            link.digital_write(BASE_LOCK, True)  # an input pin
    finally:
        link.close()


# -- the Firmata board resets when its port opens ------------------------------------------------

@pytest.mark.parametrize('sim', [{'boot_s': 2.0}], indirect=True)
def test_a_board_that_resets_on_open_is_set_up_only_after_its_firmware_report(sim):
    """An Uno's bootloader and version blink (2 s here): what is sent meanwhile is lost, so the
    link holds its pin set-up until the board announces itself, and refuses writes till then."""
    link = firmata_link(sim, setup=FirmataSetup(firmware_timeout_s=5.0))
    t_open = time.monotonic()
    link.open()
    try:
        wait_until(lambda: sim['board'].stats['resets'] == 2, 1.0, 'the reset on open')
        assert not link.wait_ready(1.0) and link.status() == 'waiting for the firmware report'
        assert link.digital_write(MAGNET, True) is False and link.digital_read(BASE_LOCK) is None
        assert link.wait_ready(link.setup_timeout_s), link.status()
        assert time.monotonic() - t_open >= 2.0 - 0.1
        assert link.setup_stats.last_boot_wait_s >= 1.9 and link.setup_stats.attempts == 1
        assert sim['board'].stats['bytes_ignored_booting'] > 0   # the queries sent during boot
        assert sim['board'].pin_modes[BASE_LOCK] == 0 and sim['board'].pin_modes[MAGNET] == 1
        assert link.digital_read(BASE_LOCK) is True and link.digital_read(GRASP) is False
        assert not sim['plant'].magnet_on     # the refused write was not kept for later
        assert link.digital_write(MAGNET, True)
        wait_until(lambda: sim['plant'].magnet_on, 2, 'magnet on')
    finally:
        link.close()


def test_lost_set_up_messages_are_retried_and_counted(sim):
    sim['board'].lose_messages(4)       # the first pin modes after the boot never arrive
    link = firmata_link(sim)
    link.open()
    try:
        assert link.wait_ready(link.setup_timeout_s), link.status()
        stats = link.link_stats()
        assert (stats['setup_attempts'], stats['setup_retries'], stats['setup_failures']) == (
            '2', '1', '0')
        assert sim['board'].stats['messages_lost'] == 4 and stats['unheard_input_pins'] == 'none'
    finally:
        link.close()


def test_pins_the_board_never_reports_fail_the_set_up_and_are_never_read(sim):
    link = firmata_link(sim, input_pins=(BASE_LOCK, 25))   # the board has 20 pins
    link.open()
    try:
        assert not link.wait_ready(link.setup_timeout_s)
        status = link.status()
        assert status.startswith('set-up failed: after 3 set-up attempts') and 'D25' in status
        assert 'D2' not in status.replace('D25', '')
        assert link.setup_stats.failures == 1 and link.setup_stats.retries == 2
        assert link.digital_read(25) is None and link.unheard_input_pins() == [25]
        assert link.digital_write(BASE_PIN, True) is False
        assert not sim['plant']._retract_cmd['base_yaw_joint']
    finally:
        link.close()


def test_a_board_that_resets_by_itself_is_set_up_again_with_its_outputs(sim):
    link = firmata_link(sim)
    link.open()
    try:
        assert link.wait_ready(link.setup_timeout_s), link.status()
        link.digital_write(MAGNET, True)
        wait_until(lambda: sim['plant'].magnet_on, 2, 'magnet on')
        sim['board'].reset()             # a brown-out: outputs off, modes lost
        assert not sim['plant'].magnet_on
        wait_until(lambda: link.setup_stats.board_resets == 1, 3, 'the reset noticed')
        wait_until(lambda: link.ready and sim['plant'].magnet_on, 3, 'set up again')
        assert link.setup_stats.attempts == 2
    finally:
        link.close()


# -- the arm controller on the emulated devices --------------------------------------------------

def make_controller(sim, **config):
    bus = PowerCubeBus(BusConfig(interface='slcan', channel=str(sim['dir'] / 'can0'),
                                 reply_timeout_s=0.05, retries=2))
    link = firmata_link(sim)
    bus.open()
    link.open()
    assert link.wait_ready(link.setup_timeout_s), link.status()
    ctl = ArmController(bus, link, dataclasses.replace(DRIVER.controller, **config))
    return ctl, bus, link


@pytest.fixture
def controller(request, sim):
    made = []

    def make(**config):
        made.append(make_controller(sim, **config))
        return made[-1][0]
    yield make
    for ctl, bus, link in made:
        ctl.stop_polling()
        link.close()
        bus.close()


OLD_FIRMWARE = 0x2410      # before PosStateDio


@pytest.mark.parametrize('sim', [{'modules': {
    'base_yaw_joint': {'version': OLD_FIRMWARE},
    'wrist_yaw_joint': {'config_word': ConfigFlag.SYNC_MOTION}}}], indirect=True)
def test_old_firmware_is_polled_without_pos_state_dio_and_sync_motion_is_released(
        sim, controller):
    ctl = controller()
    # the 100 Hz poll's PosStateDio is unknown to the old firmware
    assert isinstance(ctl.bus.poll([BASE_ID])[BASE_ID], PowerCubeTimeout)
    ctl.start_up()
    ctl.activate()
    ctl.poll_once()
    base = ctl.module_report('base_yaw_joint')[2]
    assert base['poll'] == 'position_and_state' and base['firmware_version'] == '0x2410'
    assert ctl.health['base_yaw_joint'].responding and ctl.health['base_yaw_joint'].sample
    wrist = ctl.module_report('wrist_yaw_joint')[2]
    assert wrist['config_flags'] == 'SYNC_MOTION' and wrist['poll'] == 'pos_state_dio'
    ctl.start_polling()
    ctl.move({'base_yaw_joint': 0.2, 'wrist_yaw_joint': -0.2})
    wait_until(lambda: abs(sim['plant'].motor['base_yaw_joint'] - 0.2) < 1e-6
               and abs(sim['plant'].motor['wrist_yaw_joint'] + 0.2) < 1e-6, 5,
               'both ramps done (the SYNC_MOTION one released by START_MOVE)')
    wait_until(lambda: abs(ctl.health['base_yaw_joint'].sample.position_rad - 0.2) < 1e-6, 2,
               'the old module polled at its target')
    assert not ctl.fault_reason()


@pytest.mark.parametrize('sim,watchdog_period_s,refused', [
    ({'modules': {'wrist_yaw_joint': {'config_word': ConfigFlag.DISABLE_ACK}}}, 0.0,
     'wrist_yaw_joint: module 12 .* has DISABLE_ACK set'),
    ({'modules': {'wrist_pitch_joint': {'config_word': ConfigFlag.WATCHDOG_ENABLE}}}, 0.0,
     'wrist_pitch_joint: module 11 .* WATCHDOG_ENABLE set but watchdog_period_s is 0'),
], indirect=['sim'])
def test_a_config_word_the_driver_cannot_work_with_refuses_start_up(
        sim, controller, watchdog_period_s, refused):
    ctl = controller(watchdog_period_s=watchdog_period_s)
    with pytest.raises(PowerCubeDeviceStateError, match=refused):
        ctl.start_up()
    assert sim['cubes'].stats['acks_disabled'] == 0   # refused before any command


def test_the_module_watchdog_stops_the_arm_when_the_driver_stops_refreshing(sim, controller):
    ctl = controller(watchdog_period_s=0.04)
    ctl.start_up()
    assert all(m.params[0x39] & ConfigFlag.WATCHDOG_ENABLE for m in sim['cubes'].modules.values())
    ctl.start_polling()
    ctl.activate()
    wait_until(lambda: ctl.stats.watchdog_refreshes >= 12, 3, 'half a second of refreshes')
    assert sim['cubes'].stats['watchdog_expiries'] == 0 and not ctl.fault_reason()
    ctl.move({'wrist_pitch_joint': 1.5})        # a 2 s ramp
    wait_until(lambda: sim['plant'].motor['wrist_pitch_joint'] > 0.1, 2, 'ramp under way')
    ctl.stop_polling()                         # the driver dies: no more refreshes
    t_dead = time.monotonic()
    wait_until(lambda: sim['cubes'].stats['watchdog_expiries'] == 3, 1.0, 'watchdog expiry')
    assert time.monotonic() - t_dead < 0.25 + 0.15
    assert sim['plant'].motor['wrist_pitch_joint'] < 1.0
    assert sim['cubes'].modules[PITCH_ID].mode == 'idle'      # stopped, not ramping on
    state = ctl.bus.state(PITCH_ID)
    assert state.faulted and state.has(StateFlag.COMM_ERROR)


def test_shutdown_de_energises_the_outputs_unless_the_grasp_holds_a_door(sim, controller):
    ctl = controller()
    ctl.start_up()
    ctl.start_polling()
    ctl.activate()
    ok, msg = ctl.set_engaged(False)
    assert ok, msg
    board = sim['board']
    assert board.outputs[BASE_PIN] and board.outputs[WRIST_PIN]
    ok, msg = ctl.set_magnet(True)                  # the plate is held
    assert ok, msg
    done = ctl.safe_outputs()
    assert done.startswith('grasp held')
    assert board.outputs[BASE_PIN] and board.outputs[MAGNET]
    sim['plant'].magnet_works = False               # nothing held any more
    wait_until(lambda: ctl.grasp_attached() is False, 2, 'no contact')
    assert ctl.safe_outputs().startswith('safe state:')
    wait_until(lambda: not any(board.outputs[p] for p in (BASE_PIN, WRIST_PIN, MAGNET)), 2,
               'every output off')
    wait_until(lambda: link_reads_locked(ctl), 3, 'the pins sprung back in')
    assert set(ctl.clutch.values()) == {ClutchState.REENGAGING}


def link_reads_locked(ctl):
    return ctl.pin_locked('base_yaw_joint') is True and ctl.pin_locked('wrist_yaw_joint') is True


def test_a_controller_on_an_unready_board_refuses_start_up_and_the_solenoids(sim):
    bus = PowerCubeBus(BusConfig(interface='slcan', channel=str(sim['dir'] / 'can0'),
                                 reply_timeout_s=0.05, retries=2))
    link = firmata_link(sim, input_pins=(BASE_LOCK, WRIST_LOCK, GRASP, 25))
    bus.open()
    link.open()
    try:
        assert not link.wait_ready(link.setup_timeout_s)
        ctl = ArmController(bus, link, DRIVER.controller)
        with pytest.raises(CommandRefused, match='I/O bridge set-up failed: .*D25'):
            ctl.start_up()
        ok, msg = ctl.set_engaged(False)
        assert not ok and 'I/O bridge set-up failed' in msg
        assert ctl.pin_locked('base_yaw_joint') is None and not ctl.clutch_engaged()
        assert not any(sim['board'].outputs.values())
    finally:
        link.close()
        bus.close()


def test_a_move_whose_reply_was_lost_stops_the_arm_and_the_next_command_moves_it(sim, controller):
    """A loaded machine (or a noisy bus) can lose the replies to one move's set-up: the driver
    refuses that move and halts the arm (a joint may have started), but the halt is its own,
    not a fault, so the next command moves. Seen in a sweep: the halted modules answered every
    later move NOT_READY until the trial timed out in position_arm."""
    ctl = controller()
    ctl.start_up()
    ctl.activate()
    sim['cubes'].set_replies_lost(BASE_ID, True)
    with pytest.raises(CommandRefused, match='base_yaw_joint: module 13 rejected the move'):
        ctl.move({'base_yaw_joint': 0.3})
    sim['cubes'].set_replies_lost(BASE_ID, False)
    assert sim['cubes'].stats['replies_lost'] >= 3 and not ctl.fault_reason()
    ctl.move({'base_yaw_joint': 0.3})
    wait_until(lambda: abs(sim['plant'].motor['base_yaw_joint'] - 0.3) < 1e-6, 5,
               'the next command moved the joint')


def test_a_move_a_module_refuses_for_its_state_is_not_reset_by_the_driver(sim, controller):
    """Only the driver's own halt after lost replies is reset: a module that refuses the move
    itself (ERROR here) keeps its state for the poll to latch as a fault."""
    ctl = controller()
    ctl.start_up()
    ctl.activate()
    before = sim['plant'].motor['base_yaw_joint']
    sim['cubes'].set_fault(BASE_ID, StateFlag.ERROR)
    for _ in range(2):
        with pytest.raises(CommandRefused, match='module 13 is not ready for motion'):
            ctl.move({'base_yaw_joint': 0.3})
    assert sim['cubes'].modules[BASE_ID].state & StateFlag.ERROR
    assert sim['plant'].motor['base_yaw_joint'] == pytest.approx(before, abs=1e-6)
