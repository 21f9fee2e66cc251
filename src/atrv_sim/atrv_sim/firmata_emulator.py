"""A microcontroller running StandardFirmata on a pseudo-terminal, wired to the arm's I/O.

Solenoid output pins drive `plant.set_pin_retracted` (HIGH = energised = pin retracted), the
magnet pin drives `plant.set_magnet`, the pin-lock sensor inputs read `plant.pin_locked` and the
grasp-contact input (a hall switch on the magnet face, HIGH = plate held) reads
`plant.grasp_attached`. The pin sensors follow the solenoids only as fast as the plant lets the
pins travel, and only when the joint is within the lock tolerance (a stuck pin is a plant
fault). Like the firmware, it answers the version, firmware and pin-state queries, and reports
a digital port when reporting is enabled and on every change, sampled every
`sampling_interval_s`.

Like an Arduino whose USB-serial chip pulses reset on DTR, the board resets whenever the host
opens the port (`reset_on_open`; the pty tells it, see PtyDevice's `watch_opens`) and on
`reset()`: for `boot_s` (bootloader, then StandardFirmata's version blink) it ignores every
byte, every output is off and nothing is reported; then it announces its protocol version and
firmware, with every pin back in its default mode and reporting off. While no host holds the
port, what the board sends is lost, as on the real line. Pins at or above `total_pins` do not
exist: their modes and pin-state queries are ignored, their ports never reported.

The Firmata parsing here is independent of clutch_arm_driver's codec.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass

from atrv_sim.plant import ArmPlant
from atrv_sim.pty_device import PtyDevice
from atrv_sim.workers import Workers

INPUT, OUTPUT = 0x00, 0x01


@dataclass(frozen=True)
class FirmataEmulatorConfig:
    """The board's wiring (see atrv_sim.arm_wiring for where it comes from) and firmware."""

    solenoid_pins: tuple[tuple[str, int], ...]      # (joint, output pin) per clutched joint
    lock_sensor_pins: tuple[tuple[str, int], ...]   # (joint, input pin) per clutched joint
    magnet_pin: int
    grasp_sensor_pin: int | None          # None: the gripper has no contact sensor
    firmware_name: str = 'StandardFirmata.ino'
    firmware_version: tuple[int, int] = (2, 5)
    protocol_version: tuple[int, int] = (2, 5)
    total_pins: int = 20
    sampling_interval_s: float = 0.019
    reset_on_open: bool = True
    boot_s: float = 2.0     # bootloader + version blink: an Uno with StandardFirmata, ~1-3 s


def _two_byte(text: str) -> bytes:
    out = bytearray()
    for ch in text:
        c = ord(ch)
        out += bytes([c & 0x7F, (c >> 7) & 0x7F])
    return bytes(out)


class FirmataEmulator:
    def __init__(self, device: PtyDevice, plant: ArmPlant,
                 config: FirmataEmulatorConfig) -> None:
        self.device = device
        self.plant = plant
        self.config = config
        self._solenoids = dict((pin, joint) for joint, pin in self.config.solenoid_pins)
        self._sensors = dict((pin, joint) for joint, pin in self.config.lock_sensor_pins)
        self._lock = threading.RLock()
        self._write_lock = threading.Lock()
        self.pin_modes: dict[int, int] = {}
        self.outputs: dict[int, bool] = {}
        self._reported_ports: set[int] = set()
        self._last_sent: dict[int, int] = {}
        self._buf = bytearray()
        self._booting_until = 0.0
        self._announce_pending = False
        self._lose_messages = 0
        self.stats = {'bytes_rx': 0, 'messages': 0, 'unknown_bytes': 0, 'reports_sent': 0,
                      'garbage_injected': 0, 'resets': 0, 'bytes_ignored_booting': 0,
                      'messages_lost': 0, 'bytes_unheard': 0}
        self._workers = Workers()
        self._stop = self._workers.stop_event
        if config.reset_on_open:
            device.watch_opens()

    # -- lifecycle -----------------------------------------------------------------------------
    def start(self) -> None:
        if self._workers.running:
            return
        self.device.poll_opens()   # opens before power-up are not resets
        self.reset()               # power-up: boots, then announces
        self._workers.start((self._rx_loop, 'firmata-rx'), (self._sample_loop, 'firmata-io'))

    def reset(self) -> None:
        """The microcontroller resets: outputs off, modes and reporting lost, boot, announce."""
        with self._lock:
            self.stats['resets'] += 1
            self.pin_modes.clear()
            self._reported_ports.clear()
            self._last_sent.clear()
            self.outputs.clear()
            self._buf.clear()
            for joint in self._solenoids.values():
                self.plant.set_pin_retracted(joint, False)
            self.plant.set_magnet(False)
            self._booting_until = time.monotonic() + self.config.boot_s
            self._announce_pending = True

    @property
    def booting(self) -> bool:
        return time.monotonic() < self._booting_until

    def lose_messages(self, count: int) -> None:
        """The next `count` host messages after boot are lost on the line (a set-up fault)."""
        with self._lock:
            self._lose_messages = count

    def stop(self) -> None:
        self._workers.stop()

    def inject_garbage(self, data: bytes | None = None) -> int:
        """Bytes no firmware sends: stray data bytes, unknown commands, a cut-off sysex."""
        if data is None:
            data = os.urandom(24) + bytes([0x91, 0x05, 0xF0, 0x79, 0x02, 0x33, 0x42, 0x90])
        self.stats['garbage_injected'] += len(data)
        self._send(data)
        return len(data)

    # -- board -> host -------------------------------------------------------------------------
    def _send(self, data: bytes) -> None:
        with self._write_lock:
            if self.config.reset_on_open and not self.device.host_openers:
                self.stats['bytes_unheard'] += len(data)
                return
            self.device.write(data)

    def _on_open(self) -> None:
        if self.config.reset_on_open:
            self.reset()

    def _announce(self) -> None:
        major, minor = self.config.protocol_version
        self._send(bytes([0xF9, major, minor]))
        self._send_firmware()

    def _send_firmware(self) -> None:
        major, minor = self.config.firmware_version
        self._send(bytes([0xF0, 0x79, major, minor]) + _two_byte(self.config.firmware_name)
                   + bytes([0xF7]))

    def _pin_level(self, pin: int) -> bool:
        if self.pin_modes.get(pin) == OUTPUT:
            return self.outputs.get(pin, False)
        if pin == self.config.grasp_sensor_pin:
            return self.plant.grasp_attached()
        joint = self._sensors.get(pin)
        return self.plant.pin_locked(joint) if joint is not None else False

    def _port_mask(self, port: int) -> int:
        mask = 0
        for i in range(8):
            pin = port * 8 + i
            if self.pin_modes.get(pin, OUTPUT) == INPUT and self._pin_level(pin):
                mask |= 1 << i
        return mask

    def _report_port(self, port: int, force: bool) -> None:
        mask = self._port_mask(port)
        if force or self._last_sent.get(port) != mask:
            self._last_sent[port] = mask
            self.stats['reports_sent'] += 1
            self._send(bytes([0x90 | port, mask & 0x7F, (mask >> 7) & 1]))

    def _sample_loop(self) -> None:
        while not self._stop.wait(self.config.sampling_interval_s):
            if self.booting:
                continue
            with self._lock:
                if self._announce_pending:
                    self._announce_pending = False
                    self._announce()
                for port in sorted(self._reported_ports):
                    self._report_port(port, force=False)

    # -- host -> board -------------------------------------------------------------------------
    def _rx_loop(self) -> None:
        while not self._stop.is_set():
            data = self.device.read(timeout_s=0.05)
            # after the read: the open that came before these bytes is already reported
            if self.device.poll_opens():
                self._on_open()
            if not data:
                continue
            self.stats['bytes_rx'] += len(data)
            if self.booting or self._announce_pending:
                self.stats['bytes_ignored_booting'] += len(data)
                continue
            for b in data:
                self._byte(b)

    @staticmethod
    def _length(cmd: int) -> int | None:
        if cmd & 0xF0 in (0x90, 0xE0) or cmd in (0xF4, 0xF5, 0xF9):
            return 2 if cmd != 0xF9 else 0
        if cmd & 0xF0 in (0xC0, 0xD0):
            return 1
        if cmd == 0xFF:
            return 0
        return None

    def _byte(self, b: int) -> None:
        buf = self._buf
        if buf and buf[0] == 0xF0:
            if b == 0xF7:
                body = bytes(buf[1:])
                buf.clear()
                self.stats['messages'] += 1
                with self._lock:
                    if not self._message_lost():
                        self._sysex(body)
            elif b & 0x80 or len(buf) > 128:
                self.stats['unknown_bytes'] += len(buf)
                buf.clear()
                if b & 0x80:
                    self._byte(b)
            else:
                buf.append(b)
            return
        if b & 0x80:
            if buf:
                self.stats['unknown_bytes'] += len(buf)
                buf.clear()
            if b != 0xF0 and self._length(b) is None:
                self.stats['unknown_bytes'] += 1
                return
            buf.append(b)
            if b == 0xF0:
                return
        elif not buf:
            self.stats['unknown_bytes'] += 1
            return
        else:
            buf.append(b)
        need = self._length(buf[0])
        if need is not None and len(buf) - 1 >= need:
            msg = bytes(buf)
            buf.clear()
            self.stats['messages'] += 1
            with self._lock:
                if not self._message_lost():
                    self._command(msg)

    def _message_lost(self) -> bool:
        if self._lose_messages <= 0:
            return False
        self._lose_messages -= 1
        self.stats['messages_lost'] += 1
        return True

    def _command(self, msg: bytes) -> None:
        cmd = msg[0]
        if cmd == 0xF9:
            major, minor = self.config.protocol_version
            self._send(bytes([0xF9, major, minor]))
        elif cmd == 0xFF:
            self.pin_modes.clear()
            self._reported_ports.clear()
            for pin in list(self.outputs):
                self._write_pin(pin, False)
        elif cmd == 0xF4:
            pin, mode = msg[1], msg[2]
            if pin < self.config.total_pins:
                self.pin_modes[pin] = mode
        elif cmd == 0xF5:
            self._write_pin(msg[1], bool(msg[2]))
        elif cmd & 0xF0 == 0x90:
            port, mask = cmd & 0x0F, msg[1] | (msg[2] << 7)
            for i in range(8):
                pin = port * 8 + i
                if self.pin_modes.get(pin) == OUTPUT:
                    self._write_pin(pin, bool(mask >> i & 1))
        elif cmd & 0xF0 == 0xD0:
            port = cmd & 0x0F
            if port * 8 >= self.config.total_pins:
                return
            if msg[1]:
                self._reported_ports.add(port)
                self._report_port(port, force=True)  # as StandardFirmata: report at once
            else:
                self._reported_ports.discard(port)

    def _write_pin(self, pin: int, level: bool) -> None:
        if self.pin_modes.get(pin) != OUTPUT:
            return
        self.outputs[pin] = level
        joint = self._solenoids.get(pin)
        if joint is not None:
            self.plant.set_pin_retracted(joint, level)
        elif pin == self.config.magnet_pin:
            self.plant.set_magnet(level)

    def _sysex(self, body: bytes) -> None:
        if not body:
            return
        if body[0] == 0x79:
            self._send_firmware()
        elif body[0] == 0x6B:  # capability query: digital in/out on every pin
            out = bytearray([0xF0, 0x6C])
            for _ in range(self.config.total_pins):
                out += bytes([INPUT, 1, OUTPUT, 1, 0x7F])
            self._send(bytes(out) + b'\xF7')
        elif body[0] == 0x6D and len(body) >= 2 and body[1] < self.config.total_pins:
            pin = body[1]  # pin state query
            self._send(bytes([0xF0, 0x6E, pin, self.pin_modes.get(pin, OUTPUT) & 0x7F,
                              int(self._pin_level(pin)), 0xF7]))


