"""StandardFirmata client on a serial port: pin modes, digital outputs, reported digital inputs.

An Arduino resets when its port is opened (DTR) and spends one to three seconds in the
bootloader and the version blink, deaf to anything sent meanwhile. So after every (re)connect
the link sets the board up on a thread of its own: it waits (bounded by `firmware_timeout_s`,
asking again every `query_interval_s`) for the board's firmware report, then sends the pin
modes, the output levels it was commanded, the port reporting and a pin-state query for every
pin, and waits (`confirm_timeout_s`) until it has heard every input pin: its port reported and
its mode confirmed INPUT, every output's mode confirmed OUTPUT. Whatever is still unheard gets
the whole set-up again, at most `attempts` times; then the link reports the set-up failed and
names the pins. A firmware report while set up means the board reset by itself (a brown-out):
it is counted and the set-up runs again.

Until set-up is complete the link is not `ready`: writes are refused (and not remembered), and
an input pin not heard since the last (re)connect reads None, never a level.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass

from atrv_common.serial_link import SerialLink
from clutch_arm_driver.firmata_codec import (
    DigitalPortReport,
    FirmataDecoder,
    FirmwareReport,
    PinMode,
    PinStateReport,
    ProtocolVersion,
    encode_digital_port,
    encode_query_firmware,
    encode_query_pin_state,
    encode_report_digital,
    encode_set_pin_mode,
)

QUERY_REPLY_WINDOW_S = 0.25     # a firmware report later than this after a query was not asked
WAITING, CONFIGURING, READY, FAILED, DISCONNECTED = (
    'waiting for the firmware report', 'configuring pins', 'ready', 'set-up failed',
    'disconnected')


@dataclass(frozen=True)
class FirmataSetup:
    """How long and how often the link tries to set the board up after opening its port."""

    firmware_timeout_s: float = 5.0
    query_interval_s: float = 1.0
    confirm_timeout_s: float = 0.5
    attempts: int = 3


@dataclass
class SetupStats:
    attempts: int = 0          # pin set-ups sent
    retries: int = 0           # ... that were a repeat after one went unheard
    failures: int = 0          # set-ups given up
    board_resets: int = 0      # firmware reports while set up: the board reset by itself
    last_boot_wait_s: float = float('nan')   # open (or reset) to firmware report
    last_problem: str = ''

    def as_dict(self) -> dict[str, str]:
        out = {f'setup_{k}': str(v) for k, v in self.__dict__.items()
               if k not in ('board_resets', 'last_boot_wait_s')}
        out['board_resets'] = str(self.board_resets)
        out['boot_wait_s'] = f'{self.last_boot_wait_s:.2f}'
        return out


class FirmataLink(SerialLink):
    def __init__(self, url: str, baudrate: int = 57600, *, output_pins: Iterable[int] = (),
                 input_pins: Iterable[int] = (), setup: FirmataSetup | None = None,
                 **kwargs) -> None:
        super().__init__(url, baudrate, on_connect=self._on_connect, **kwargs)
        self.output_pins = tuple(output_pins)
        self.input_pins = tuple(input_pins)
        self.setup = setup or FirmataSetup()
        self.decoder = FirmataDecoder()
        self.setup_stats = SetupStats()
        self._state_lock = threading.Condition()
        self._out_ports: dict[int, int] = {}
        self._in_ports: dict[int, int] = {}
        self._modes_heard: dict[int, int] = {}
        self._reports = 0
        self._generation = 0
        self._last_query_t = -float('inf')
        self.setup_state = DISCONNECTED
        self.firmware: FirmwareReport | None = None
        self.version: ProtocolVersion | None = None

    # -- board set-up --------------------------------------------------------------------------
    def _on_connect(self) -> None:
        """A fresh port: forget what the board said before and set it up anew."""
        with self._state_lock:
            self._start_setup_locked()

    def _start_setup_locked(self) -> None:
        self._generation += 1
        self.firmware = None
        self._in_ports.clear()
        self._modes_heard.clear()
        self.setup_state = WAITING
        self._state_lock.notify_all()
        threading.Thread(target=self._set_up, args=(self._generation, time.monotonic()),
                         name=f'firmata-setup:{self.url}', daemon=True).start()

    def _current(self, generation: int) -> bool:
        return generation == self._generation and not self._stop.is_set()

    def _set_up(self, generation: int, t_start: float) -> None:
        s = self.setup
        deadline = t_start + s.firmware_timeout_s
        with self._state_lock:
            while self._current(generation) and self.firmware is None:
                now = time.monotonic()
                if now >= deadline:
                    self._fail(generation, f'no firmware report within '
                               f'{s.firmware_timeout_s:.1f} s of opening the port (is the '
                               'board running StandardFirmata at this baud rate?)')
                    return
                if now - self._last_query_t >= s.query_interval_s:
                    self._last_query_t = now
                    self._state_lock.release()
                    try:
                        self.write(encode_query_firmware())
                    finally:
                        self._state_lock.acquire()
                    continue
                self._state_lock.wait(min(deadline - now, s.query_interval_s, 0.05))
            if not self._current(generation):
                return
            self.setup_stats.last_boot_wait_s = time.monotonic() - t_start
            self.setup_state = CONFIGURING
        missing: list[str] = []
        for attempt in range(s.attempts):
            with self._state_lock:
                if not self._current(generation):
                    return
                self._in_ports.clear()
                self._modes_heard.clear()
                self.setup_stats.attempts += 1
                if attempt:
                    self.setup_stats.retries += 1
                data = self._setup_bytes()
            self.write(data)
            wait_until = time.monotonic() + s.confirm_timeout_s
            with self._state_lock:
                while self._current(generation):
                    missing = self._unheard_locked()
                    remaining = wait_until - time.monotonic()
                    if not missing or remaining <= 0:
                        break
                    self._state_lock.wait(min(remaining, 0.05))
                if not self._current(generation):
                    return
                if not missing:
                    self.setup_state = READY
                    self.setup_stats.last_problem = ''
                    self._state_lock.notify_all()
                    return
        with self._state_lock:
            self._fail(generation, f'after {s.attempts} set-up attempts of '
                       f'{s.confirm_timeout_s:.2f} s: ' + '; '.join(missing))

    def _fail(self, generation: int, problem: str) -> None:
        """(lock held) Give this set-up up."""
        if not self._current(generation):
            return
        self.setup_state = FAILED
        self.setup_stats.failures += 1
        self.setup_stats.last_problem = problem
        self._state_lock.notify_all()

    def _setup_bytes(self) -> bytes:
        """(lock held) Pin modes, remembered outputs, port reporting, pin-state queries."""
        data = bytearray()
        for pin in self.output_pins:
            data += encode_set_pin_mode(pin, PinMode.OUTPUT)
        for pin in self.input_pins:
            data += encode_set_pin_mode(pin, PinMode.INPUT)
        for port, mask in sorted(self._out_ports.items()):
            data += encode_digital_port(port, mask)
        for port in sorted({p // 8 for p in self.input_pins}):
            data += encode_report_digital(port, True)
        for pin in (*self.output_pins, *self.input_pins):
            data += encode_query_pin_state(pin)
        return bytes(data)

    def _unheard_locked(self) -> list[str]:
        """What the board has not confirmed yet, in words (empty: every pin heard)."""
        no_report = [p for p in self.input_pins if p // 8 not in self._in_ports]
        wrong_mode = [p for p in self.input_pins if self._modes_heard.get(p) != PinMode.INPUT]
        out_mode = [p for p in self.output_pins
                    if self._modes_heard.get(p) != PinMode.OUTPUT]
        problems = []
        if no_report:
            problems.append('no report of input pin(s) ' + _pins(no_report))
        if wrong_mode:
            problems.append('input mode not confirmed on ' + _pins(wrong_mode))
        if out_mode:
            problems.append('output mode not confirmed on ' + _pins(out_mode))
        return problems

    @property
    def ready(self) -> bool:
        return self.setup_state == READY and self.connected

    def wait_ready(self, timeout_s: float) -> bool:
        """True once set up; False when the set-up failed or `timeout_s` passed."""
        deadline = time.monotonic() + timeout_s
        with self._state_lock:
            while self.setup_state in (WAITING, CONFIGURING):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self._state_lock.wait(min(remaining, 0.05))
        return self.ready

    @property
    def setup_timeout_s(self) -> float:
        """The longest one set-up can take."""
        s = self.setup
        return s.firmware_timeout_s + s.attempts * s.confirm_timeout_s + 0.5

    def status(self) -> str:
        """One line for /diagnostics: the set-up state and, when it failed, why."""
        if not self.connected:
            return DISCONNECTED
        if self.setup_state == FAILED:
            return f'{FAILED}: {self.setup_stats.last_problem}'
        return self.setup_state

    def unheard_input_pins(self) -> list[int]:
        with self._state_lock:
            return [p for p in self.input_pins if not self._heard_locked(p)]

    def _heard_locked(self, pin: int) -> bool:
        return pin // 8 in self._in_ports and self._modes_heard.get(pin) == PinMode.INPUT

    def _drop_port(self, reason: str) -> None:
        super()._drop_port(reason)
        with self._state_lock:
            self._generation += 1       # a set-up in flight is for the old port
            self.setup_state = DISCONNECTED
            self._in_ports.clear()
            self._modes_heard.clear()
            self._state_lock.notify_all()

    # -- receive -------------------------------------------------------------------------------
    def _on_bytes(self, data: bytes) -> None:
        for msg in self.decoder.feed(data):
            with self._state_lock:
                if isinstance(msg, DigitalPortReport):
                    self._in_ports[msg.port] = msg.mask
                    self._reports += 1
                elif isinstance(msg, PinStateReport):
                    self._modes_heard[msg.pin] = msg.mode
                elif isinstance(msg, FirmwareReport):
                    self.firmware = msg
                    # unasked while set up: the board has reset and lost its pin set-up
                    if self.setup_state == READY \
                            and time.monotonic() - self._last_query_t > QUERY_REPLY_WINDOW_S:
                        self.setup_stats.board_resets += 1
                        self._start_setup_locked()
                        self.firmware = msg
                elif isinstance(msg, ProtocolVersion):
                    self.version = msg
                self._state_lock.notify_all()

    # -- pins ----------------------------------------------------------------------------------
    def digital_write(self, pin: int, value: bool) -> bool:
        """Set one output pin (the whole port message is sent, as StandardFirmata expects).

        False, and nothing remembered, while the board is not set up."""
        if pin not in self.output_pins:
            raise ValueError(f'pin {pin} is not configured as an output')
        port = pin // 8
        with self._state_lock:
            if self.setup_state != READY:
                return False
            mask = self._out_ports.get(port, 0)
            mask = mask | (1 << (pin % 8)) if value else mask & ~(1 << (pin % 8))
            self._out_ports[port] = mask
        return self.write(encode_digital_port(port, mask))

    def output_level(self, pin: int) -> bool:
        with self._state_lock:
            return bool(self._out_ports.get(pin // 8, 0) >> (pin % 8) & 1)

    def digital_read(self, pin: int) -> bool | None:
        """Last reported level of an input pin; None until the board has been heard on it
        since the port was (re)opened."""
        with self._state_lock:
            if not self._heard_locked(pin):
                return None
            mask = self._in_ports[pin // 8]
        return bool(mask >> (pin % 8) & 1)

    def query_firmware(self, timeout_s: float = 1.0) -> FirmwareReport | None:
        with self._state_lock:
            self.firmware = None
            self._last_query_t = time.monotonic()
        self.write(encode_query_firmware())
        deadline = time.monotonic() + timeout_s
        with self._state_lock:
            while self.firmware is None:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._state_lock.wait(min(remaining, 0.05))
            return self.firmware

    def link_stats(self) -> dict[str, str]:
        out = self.stats.as_dict()
        out.update(self.setup_stats.as_dict())
        unheard = self.unheard_input_pins()
        out.update({
            'setup_state': self.status(),
            'unheard_input_pins': _pins(unheard) if unheard else 'none',
            'messages': str(self.decoder.messages),
            'discarded_bytes': str(self.decoder.discarded_bytes),
            'bad_messages': str(self.decoder.bad_messages),
            'digital_reports': str(self._reports),
            'firmware': (f'{self.firmware.name} {self.firmware.major}.{self.firmware.minor}'
                         if self.firmware else 'unknown'),
        })
        return out


def _pins(pins: Iterable[int]) -> str:
    return ', '.join(f'D{p}' for p in pins)
