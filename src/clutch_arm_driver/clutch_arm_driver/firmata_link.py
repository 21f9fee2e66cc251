"""StandardFirmata client on a serial port: pin modes, digital outputs, reported digital inputs.

The link remembers the pin configuration and output levels and re-sends them whenever the port
(re)connects, so a board that resets or a USB replug comes back in the commanded state rather
than with every solenoid released by surprise.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable

from atrv_common.serial_link import SerialLink
from clutch_arm_driver.firmata_codec import (
    DigitalPortReport,
    FirmataDecoder,
    FirmwareReport,
    PinMode,
    ProtocolVersion,
    encode_digital_port,
    encode_query_firmware,
    encode_query_version,
    encode_report_digital,
    encode_set_pin_mode,
)


class FirmataLink(SerialLink):
    def __init__(self, url: str, baudrate: int = 57600, *, output_pins: Iterable[int] = (),
                 input_pins: Iterable[int] = (), **kwargs) -> None:
        super().__init__(url, baudrate, on_connect=self._configure_board, **kwargs)
        self.output_pins = tuple(output_pins)
        self.input_pins = tuple(input_pins)
        self.decoder = FirmataDecoder()
        self._state_lock = threading.Condition()
        self._out_ports: dict[int, int] = {}
        self._in_ports: dict[int, int] = {}
        self._reports = 0
        self.firmware: FirmwareReport | None = None
        self.version: ProtocolVersion | None = None

    # -- board set-up --------------------------------------------------------------------------
    def _configure_board(self) -> None:
        """Pin modes, output levels and reporting; runs on every (re)connect."""
        self.write(encode_query_version() + encode_query_firmware())
        data = bytearray()
        for pin in self.output_pins:
            data += encode_set_pin_mode(pin, PinMode.OUTPUT)
        for pin in self.input_pins:
            data += encode_set_pin_mode(pin, PinMode.INPUT)
        with self._state_lock:
            for port, mask in sorted(self._out_ports.items()):
                data += encode_digital_port(port, mask)
        for port in sorted({p // 8 for p in self.input_pins}):
            data += encode_report_digital(port, True)
        self.write(bytes(data))

    # -- receive -------------------------------------------------------------------------------
    def _on_bytes(self, data: bytes) -> None:
        for msg in self.decoder.feed(data):
            with self._state_lock:
                if isinstance(msg, DigitalPortReport):
                    self._in_ports[msg.port] = msg.mask
                    self._reports += 1
                elif isinstance(msg, FirmwareReport):
                    self.firmware = msg
                elif isinstance(msg, ProtocolVersion):
                    self.version = msg
                self._state_lock.notify_all()

    # -- pins ----------------------------------------------------------------------------------
    def digital_write(self, pin: int, value: bool) -> bool:
        """Set one output pin (the whole port message is sent, as StandardFirmata expects)."""
        if pin not in self.output_pins:
            raise ValueError(f'pin {pin} is not configured as an output')
        port = pin // 8
        with self._state_lock:
            mask = self._out_ports.get(port, 0)
            mask = mask | (1 << (pin % 8)) if value else mask & ~(1 << (pin % 8))
            self._out_ports[port] = mask
        return self.write(encode_digital_port(port, mask))

    def output_level(self, pin: int) -> bool:
        with self._state_lock:
            return bool(self._out_ports.get(pin // 8, 0) >> (pin % 8) & 1)

    def digital_read(self, pin: int) -> bool | None:
        """Last reported level of an input pin; None until the board has reported its port."""
        with self._state_lock:
            mask = self._in_ports.get(pin // 8)
        return None if mask is None else bool(mask >> (pin % 8) & 1)

    def wait_for_inputs(self, timeout_s: float) -> bool:
        """True once every input pin's port has been reported."""
        deadline = time.monotonic() + timeout_s
        ports = {p // 8 for p in self.input_pins}
        with self._state_lock:
            while not ports <= set(self._in_ports):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._state_lock.wait(min(remaining, 0.05))
        return True

    def query_firmware(self, timeout_s: float = 1.0) -> FirmwareReport | None:
        with self._state_lock:
            self.firmware = None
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
        out.update({
            'messages': str(self.decoder.messages),
            'discarded_bytes': str(self.decoder.discarded_bytes),
            'bad_messages': str(self.decoder.bad_messages),
            'digital_reports': str(self._reports),
            'firmware': (f'{self.firmware.name} {self.firmware.major}.{self.firmware.minor}'
                         if self.firmware else 'unknown'),
        })
        return out
