"""rFLEX over a serial port: the shared SerialLink plus the stream decoder."""

from __future__ import annotations

import threading
from collections.abc import Callable

from atrv_base_bridge.codec import (
    Packet,
    RflexLinkError,
    RflexPayloadError,
    StreamDecoder,
    encode_packet,
)
from atrv_common.serial_link import LinkError, SerialLink


class RflexLink(SerialLink):
    """Reader thread -> `StreamDecoder` -> `on_packet(packet)`; `send(packet)` encodes and writes.

    Garbage, checksum and framing errors are counted by the decoder (never raised); the base
    class reopens a vanished port with backoff and calls `on_connect` each time it is back.
    """

    def __init__(self, url: str, baudrate: int = 115200, *, stuffing: bool = True,
                 on_packet: Callable[[Packet], None] | None = None,
                 on_connect: Callable[[], None] | None = None, **kwargs) -> None:
        super().__init__(url, baudrate, on_connect=on_connect, **kwargs)
        self.stuffing = stuffing
        self.decoder = StreamDecoder()
        self._decoder_lock = threading.Lock()
        self._on_packet = on_packet
        self.packets_tx = 0
        self.encode_errors = 0

    def open(self) -> None:
        try:
            super().open()
        except LinkError as exc:
            raise RflexLinkError(str(exc)) from exc

    def _on_bytes(self, data: bytes) -> None:
        with self._decoder_lock:
            packets = self.decoder.feed(data)
        if self._on_packet is not None:
            for packet in packets:
                self._on_packet(packet)

    def send(self, packet: Packet) -> bool:
        """Write one packet; False if the port is down or the packet cannot be sent unstuffed."""
        try:
            wire = encode_packet(packet, stuffing=self.stuffing)
        except RflexPayloadError as exc:
            self.encode_errors += 1
            self.stats.last_error = f'encode: {exc}'
            return False
        ok = self.write(wire)
        if ok:
            self.packets_tx += 1
        return ok

    def statistics(self) -> dict[str, str]:
        values = self.stats.as_dict()
        with self._decoder_lock:
            values.update({k: str(v) for k, v in self.decoder.stats.as_dict().items()})
        values['packets_tx'] = str(self.packets_tx)
        values['encode_errors'] = str(self.encode_errors)
        return values
