"""SCHUNK PowerCube modules (several ids on one CAN bus) behind an SLCAN adapter.

Each module keeps its parameters and state word, answers GET/PUT with the ACKs of
docs/hardware-protocols.md, and runs its own trapezoidal ramp (MaxVel/MaxAcc or
the TargetVel/TargetAcc profile) on the emulator's thread, commanding the motor side of the
plant. The encoder is motor-side: the module reports its own motor angle, not the joint. Faults:
a module can be made silent (no ACKs at all, as if unplugged), its replies lost (`set_replies_lost`:
it carries out what it is sent but its ACKs never arrive, as when a loaded adapter or an error
frame drops them) or faulty (state bits forced on, motion refused until RESET).

Each module presents its own firmware `version` and Config word (`config_word`, parameter
0x39, writable): firmware before 0x2518 does not answer PosStateDio (0x62), before 0x4601 not
the temperature (0x72). DISABLE_ACK: commands, writes and motions are carried out but not
acknowledged (reads still are). SYNC_MOTION: a motion command is held until the START_MOVE
broadcast (0x0F). WATCHDOG_ENABLE: the first watchdog broadcast (0x07) arms the watchdog; when
no refresh follows within `watchdog_timeout_s` the module stops, sets ERROR and
COMM_ERROR in its state word (how real modules report it is not documented; this is the
emulator's choice) and counts it in `watchdog_expiries`; RESET clears it, the next refresh
arms it again.

The protocol is encoded here independently of clutch_arm_driver's codec.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from dataclasses import dataclass, field

from atrv_sim.plant import ArmPlant
from atrv_sim.slcan_adapter import SlcanAdapter
from atrv_sim.workers import Workers

GET_BASE, PUT_BASE, ACK_BASE, BROADCAST = 0x0C0, 0x0E0, 0x0A0, 0x100

# state word bits
ERROR, HOME_OK, HALTED, COMM_ERROR = 0x1, 0x2, 0x4, 0x20
# Config word bits
WATCHDOG_ENABLE, DISABLE_ACK, SYNC_MOTION = 0x1000000, 0x4000000, 0x8000000
POS_STATE_DIO_SINCE, TEMPERATURE_SINCE = 0x2518, 0x4601
MOTION, RAMP_ACC, RAMP_STEADY, RAMP_DEC, RAMP_END = 0x800, 0x1000, 0x2000, 0x4000, 0x8000
INPROGRESS, BEYOND_SOFT = 0x10000, 0x4000000
RAMP_BITS = RAMP_ACC | RAMP_STEADY | RAMP_DEC | RAMP_END

# motion modes: simple / extended ACK
FRAMP, FRAMP_ACK, FVEL, FVEL_ACK = 0x04, 0x0E, 0x07, 0x11
EXTENDED_MODES = {0x0E, 0x10, 0x11, 0x12, 0x13, 0x15, 0x16, 0x17}
KNOWN_MODES = {0x04, 0x06, 0x07, 0x08, 0x09, 0x0B, 0x0C, 0x0D} | EXTENDED_MODES

FLOAT_PARAMS = {0x01, 0x03, 0x04, 0x0A, 0x0C, 0x0E, 0x3C, 0x3F, 0x41, 0x45, 0x46, 0x48, 0x4A,
                0x4C, 0x4D, 0x4F, 0x50, 0x72}
U32_PARAMS = {0x1A, 0x1B, 0x1C, 0x27, 0x39}
WRITABLE = {0x39, 0x45, 0x46, 0x48, 0x4A, 0x4C, 0x4F, 0x50}


@dataclass(frozen=True)
class PowerCubeModuleConfig:
    module_id: int
    joint: str
    min_pos_rad: float = -math.pi
    max_pos_rad: float = math.pi
    max_vel_radps: float = 1.0
    max_acc_radps2: float = 2.0
    max_cur_a: float = 5.0
    gear_ratio: float = 160.0
    inc_per_turn: int = 4096
    version: int = 0x3518
    serial_no: int = 10000
    start_angle_rad: float = 0.0  # motor angle at power-on, before homing
    homed_at_start: bool = False
    homing_vel_radps: float = 0.5
    config_word: int = 0
    watchdog_timeout_s: float = 0.25


@dataclass(frozen=True)
class PowerCubeEmulatorConfig:
    modules: tuple[PowerCubeModuleConfig, ...]
    bitrate: int
    control_rate_hz: float = 250.0


@dataclass
class _Module:
    cfg: PowerCubeModuleConfig
    pos: float
    vel: float = 0.0
    target: float = 0.0
    state: int = 0
    mode: str = 'idle'  # idle, ramp, vel, homing
    cmd_vel: float = 0.0
    silent: bool = False
    replies_lost: bool = False
    forced_bits: int = 0
    params: dict = field(default_factory=dict)
    held_motion: tuple[int, bytes] | None = None     # SYNC_MOTION: waits for START_MOVE
    watchdog_refresh_t: float | None = None         # None: watchdog not armed


class PowerCubeEmulator:
    def __init__(self, adapter: SlcanAdapter, plant: ArmPlant,
                 config: PowerCubeEmulatorConfig) -> None:
        self.adapter = adapter
        self.plant = plant
        self.config = config
        self._lock = threading.RLock()
        self.modules: dict[int, _Module] = {}
        for mc in config.modules:
            m = _Module(mc, pos=mc.start_angle_rad, target=mc.start_angle_rad,
                        state=(HOME_OK | RAMP_END) if mc.homed_at_start else RAMP_END)
            m.params = {0x45: mc.min_pos_rad, 0x46: mc.max_pos_rad, 0x48: mc.max_vel_radps,
                        0x4A: mc.max_acc_radps2, 0x4C: mc.max_cur_a, 0x4F: mc.max_vel_radps,
                        0x50: mc.max_acc_radps2, 0x39: mc.config_word}
            self.modules[mc.module_id] = m
            plant.drive_motor(mc.joint, m.pos)
        self.stats = {'requests': 0, 'acks': 0, 'ignored_frames': 0, 'broadcasts': 0,
                      'watchdogs': 0, 'garbage_injected': 0, 'watchdog_expiries': 0,
                      'replies_lost': 0, 'acks_disabled': 0}
        self._workers = Workers()
        self._stop = self._workers.stop_event
        adapter.add_listener(self._on_frame)

    # -- lifecycle -----------------------------------------------------------------------------
    def start(self) -> None:
        self._workers.start((self._run, 'powercube'))

    def stop(self) -> None:
        self._workers.stop()

    # -- faults --------------------------------------------------------------------------------
    def set_silent(self, module_id: int, silent: bool) -> None:
        with self._lock:
            self.modules[module_id].silent = silent

    def set_replies_lost(self, module_id: int, lost: bool) -> None:
        with self._lock:
            self.modules[module_id].replies_lost = lost

    def set_fault(self, module_id: int, state_bits: int) -> None:
        """Force state bits (e.g. ERROR | POWERFAULT); motion stops; RESET clears them."""
        with self._lock:
            m = self.modules[module_id]
            m.forced_bits = state_bits
            m.state |= state_bits
            if state_bits:
                self._stop_motion(m)

    def inject_garbage(self, seed: int | None = None) -> int:
        n = self.adapter.inject_garbage(seed=seed)
        self.stats['garbage_injected'] += n
        return n

    def module_for_joint(self, joint: str) -> int:
        for mid, m in self.modules.items():
            if m.cfg.joint == joint:
                return mid
        raise KeyError(joint)

    # -- bus -----------------------------------------------------------------------------------
    def _on_frame(self, arbitration_id: int, data: bytes, extended: bool) -> None:
        if extended or not data or self.adapter.bitrate != self.config.bitrate:
            self.stats['ignored_frames'] += 1
            return
        if arbitration_id == BROADCAST:
            self._broadcast(data)
            return
        if GET_BASE < arbitration_id <= GET_BASE + 31:
            kind, mid = 'get', arbitration_id - GET_BASE
        elif PUT_BASE < arbitration_id <= PUT_BASE + 31:
            kind, mid = 'put', arbitration_id - PUT_BASE
        else:
            self.stats['ignored_frames'] += 1
            return
        with self._lock:
            m = self.modules.get(mid)
            if m is None or m.silent:
                self.stats['ignored_frames'] += 1
                return
            self.stats['requests'] += 1
            reply = self._handle(m, kind, data)
            if reply is not None and kind == 'put' and m.params[0x39] & DISABLE_ACK:
                self.stats['acks_disabled'] += 1
                reply = None
            if reply is not None and m.replies_lost:
                self.stats['replies_lost'] += 1
                reply = None
        if reply is not None:
            self.stats['acks'] += 1
            self.adapter.send_frame(ACK_BASE + mid, reply)

    def _broadcast(self, data: bytes) -> None:
        self.stats['broadcasts'] += 1
        cmd = data[0]
        with self._lock:
            for m in self.modules.values():
                if m.silent:
                    continue
                if cmd == 0x00:
                    self._reset(m)
                elif cmd == 0x02:
                    self._halt(m)
                elif cmd == 0x01:
                    self._start_homing(m)
                elif cmd == 0x07:
                    self.stats['watchdogs'] += 1
                    if m.params[0x39] & WATCHDOG_ENABLE:
                        m.watchdog_refresh_t = time.monotonic()
                elif cmd == 0x0F and m.held_motion is not None:
                    mode, payload = m.held_motion
                    m.held_motion = None
                    self._motion(m, mode, payload)

    def _handle(self, m: _Module, kind: str, data: bytes) -> bytes | None:
        cmd = data[0]
        if kind == 'get':
            if cmd != 0x0A or len(data) < 2:
                return None
            value = self._param_bytes(m, data[1])
            return None if value is None else bytes([0x0A, data[1]]) + value
        if cmd == 0x00:
            self._reset(m)
            return bytes([0x00])
        if cmd == 0x01:
            self._start_homing(m)
            return bytes([0x01])
        if cmd == 0x02:
            self._halt(m)
            return bytes([0x02])
        if cmd == 0x09:
            return bytes([0x09])
        if cmd == 0x08 and len(data) >= 3:
            par = data[1]
            if par in WRITABLE:
                raw = data[2:6].ljust(4, b'\0')
                value = struct.unpack('<f', raw)[0] if par in FLOAT_PARAMS else \
                    struct.unpack('<I', raw)[0]
                if par in FLOAT_PARAMS and math.isfinite(value) or par not in FLOAT_PARAMS:
                    m.params[par] = value
            return bytes([0x08, par, 0x64])
        if cmd == 0x0B and len(data) >= 2:
            mode = data[1]
            if mode not in KNOWN_MODES:
                return None
            pre = m.pos
            if m.params[0x39] & SYNC_MOTION:
                m.held_motion = (mode, bytes(data[2:]))
            else:
                self._motion(m, mode, data[2:])
            if mode in EXTENDED_MODES:
                return bytes([0x0B, mode]) + struct.pack('<fBB', pre, self._short_state(m), 0)
            return bytes([0x0B, mode, 0x64])
        return None

    def _param_bytes(self, m: _Module, par: int) -> bytes | None:
        """The value of parameter `par`; None when this firmware does not know it."""
        c = m.cfg
        fixed = {0x01: c.gear_ratio, 0x03: c.min_pos_rad, 0x04: c.max_pos_rad,
                 0x0A: c.max_vel_radps, 0x0C: c.max_acc_radps2, 0x0E: c.max_cur_a,
                 0x3C: m.pos, 0x3F: 0.0, 0x41: m.vel, 0x4D: 0.5 if m.mode != 'idle' else 0.1,
                 0x72: 31.5, 0x1A: c.serial_no, 0x1B: 0, 0x1C: c.inc_per_turn, 0x27: m.state}
        if par == 0x1D:
            return struct.pack('<H', c.version)
        if par == 0x72 and c.version < TEMPERATURE_SINCE:
            return None
        if par == 0x20:
            return bytes([c.module_id])
        if par == 0x62:
            if c.version < POS_STATE_DIO_SINCE:
                return None
            return struct.pack('<fBB', m.pos, self._short_state(m), 0)
        value = fixed.get(par, m.params.get(par))
        if value is None:
            return b''
        if par in FLOAT_PARAMS:
            return struct.pack('<f', float(value))
        return struct.pack('<I', int(value) & 0xFFFFFFFF)

    @staticmethod
    def _short_state(m: _Module) -> int:
        s = 0
        if m.state & (ERROR | HALTED):
            s |= 0x01
        if m.state & MOTION:
            s |= 0x10
        if m.state & RAMP_END:
            s |= 0x20
        if m.state & INPROGRESS:
            s |= 0x40
        return s

    # -- module behaviour ----------------------------------------------------------------------
    def _stop_motion(self, m: _Module) -> None:
        m.mode, m.vel, m.target, m.held_motion = 'idle', 0.0, m.pos, None
        m.state = (m.state & ~(MOTION | RAMP_BITS | INPROGRESS)) | RAMP_END

    def _reset(self, m: _Module) -> None:
        m.forced_bits = 0
        m.state &= ~(ERROR | HALTED | BEYOND_SOFT | 0xFC0038)  # also power/TOW/comm faults

    def _check_watchdog(self, m: _Module, now: float) -> None:
        if m.watchdog_refresh_t is None or not m.params[0x39] & WATCHDOG_ENABLE:
            return
        if now - m.watchdog_refresh_t > m.cfg.watchdog_timeout_s:
            m.watchdog_refresh_t = None
            self.stats['watchdog_expiries'] += 1
            self._stop_motion(m)
            m.state |= ERROR | COMM_ERROR

    def _halt(self, m: _Module) -> None:
        self._stop_motion(m)
        m.state |= HALTED

    def _start_homing(self, m: _Module) -> None:
        if m.state & (ERROR | HALTED):
            return
        m.state &= ~(HOME_OK | RAMP_END)
        m.state |= MOTION | INPROGRESS
        m.mode, m.target = 'homing', 0.0

    def _motion(self, m: _Module, mode: int, payload: bytes) -> None:
        if m.state & (ERROR | HALTED) or len(payload) < 4:
            return
        value = struct.unpack('<f', payload[:4])[0] if mode in (FRAMP, FRAMP_ACK, FVEL, FVEL_ACK) \
            else None
        if value is None or not math.isfinite(value):
            return  # other modes are acknowledged but not emulated
        if mode in (FRAMP, FRAMP_ACK):
            lo, hi = m.params[0x45], m.params[0x46]
            if not lo <= value <= hi:
                m.state |= BEYOND_SOFT
                value = min(hi, max(lo, value))
            m.target, m.mode = value, 'ramp'
            m.state = (m.state & ~(RAMP_BITS)) | MOTION
        else:
            m.cmd_vel = max(-m.params[0x48], min(m.params[0x48], value))
            m.mode = 'vel'
            m.state = (m.state & ~RAMP_BITS) | MOTION

    def _run(self) -> None:
        period = 1.0 / self.config.control_rate_hz
        last = time.monotonic()
        while not self._stop.wait(period):
            now = time.monotonic()
            dt, last = min(0.05, now - last), now
            with self._lock:
                for m in self.modules.values():
                    self._check_watchdog(m, now)
                    self._step(m, dt)
                    self.plant.drive_motor(m.cfg.joint, m.pos)

    def _step(self, m: _Module, dt: float) -> None:
        m.state |= m.forced_bits
        if m.mode == 'idle':
            return
        if m.mode == 'vel':
            acc = m.params[0x4A]
            dv = max(-acc * dt, min(acc * dt, m.cmd_vel - m.vel))
            m.vel += dv
            m.pos += m.vel * dt
            lo, hi = m.params[0x45], m.params[0x46]
            if not lo <= m.pos <= hi:
                m.pos = min(hi, max(lo, m.pos))
                m.state |= BEYOND_SOFT
                self._stop_motion(m)
            return
        if m.mode == 'homing':
            vmax, acc = m.cfg.homing_vel_radps, m.cfg.max_acc_radps2
        else:
            vmax = max(1e-6, min(m.params[0x4F], m.params[0x48]))
            acc = max(1e-6, min(m.params[0x50], m.params[0x4A]))
        d = m.target - m.pos
        if abs(d) < 1e-6 and abs(m.vel) < acc * dt * 1.5:
            m.pos = m.target
            if m.mode == 'homing':
                m.state |= HOME_OK
            self._stop_motion(m)
            return
        v_des = math.copysign(min(vmax, math.sqrt(2.0 * acc * abs(d))), d)
        dv = max(-acc * dt, min(acc * dt, v_des - m.vel))
        m.vel += dv
        step = m.vel * dt
        if abs(step) >= abs(d):  # arrive this tick
            m.pos, m.vel = m.target, 0.0
        else:
            m.pos += step
        phase = RAMP_STEADY if abs(abs(m.vel) - vmax) < 1e-6 else \
            RAMP_ACC if dv * m.vel > 0 else RAMP_DEC
        m.state = (m.state & ~RAMP_BITS) | phase | MOTION
