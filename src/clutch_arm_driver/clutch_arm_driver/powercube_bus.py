"""PowerCube modules on a python-can bus: request/response matching, timeouts, retries, stats.

Any python-can interface works by configuration: socketcan on the robot, slcan on the
emulator's pseudo-terminal in simulation, virtual in unit tests. A receiver thread decodes every
frame; a request waits for the ACK with its (id, command, parameter) key, retrying a bounded
number of times. Requests with different keys may be in flight at once (one poll cycle sends a
GET to every module before waiting), requests with the same key are serialised. Garbage from
the bus (malformed SLCAN lines, frames that are not ACKs, ACKs nobody waits for) is counted,
never raised into the caller. If the interface itself fails (a USB-CAN adapter unplugged, a
socketcan device gone), the receiver drops it and reopens it with backoff; requests fail fast
with PowerCubeBusError meanwhile.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import can

from clutch_arm_driver.powercube_codec import (
    Ack,
    Command,
    CommandAck,
    Frame,
    ModuleState,
    MotionAck,
    MotionMode,
    Param,
    ParamValue,
    PowerCubeDeviceStateError,
    PowerCubeError,
    PowerCubeProtocolError,
    PowerCubeTimeout,
    SetAck,
    ShortState,
    StateFlag,
    decode_ack,
    decode_state,
    encode_broadcast,
    encode_command,
    encode_get,
    encode_motion,
    encode_set,
    is_ack_id,
    request_key,
)


class PowerCubeBusError(PowerCubeError):
    """The CAN interface itself failed (could not open, send failed)."""


@dataclass(frozen=True)
class BusConfig:
    interface: str = 'slcan'
    channel: str = ''
    bitrate: int = 500000
    reply_timeout_s: float = 0.02
    retries: int = 2
    slcan_sleep_after_open_s: float = 0.0
    send_timeout_s: float = 0.1
    reconnect_min_s: float = 0.05
    reconnect_max_s: float = 1.0


def percentile(samples: Sequence[float], q: float) -> float:
    """Nearest-rank percentile (q in 0..100); NaN for no samples."""
    if not samples:
        return math.nan
    ordered = sorted(samples)
    rank = max(0, min(len(ordered) - 1, math.ceil(q / 100.0 * len(ordered)) - 1))
    return ordered[rank]


@dataclass
class ModuleLinkStats:
    requests: int = 0
    replies: int = 0
    timeouts: int = 0
    retries: int = 0
    last_rtt_s: float = math.nan
    rtts_s: collections.deque = field(default_factory=lambda: collections.deque(maxlen=4000))

    def as_dict(self) -> dict[str, str]:
        rtts = list(self.rtts_s)
        return {
            'requests': str(self.requests), 'replies': str(self.replies),
            'timeouts': str(self.timeouts), 'retries': str(self.retries),
            'rtt_last_ms': f'{self.last_rtt_s * 1e3:.2f}',
            'rtt_p50_ms': f'{percentile(rtts, 50) * 1e3:.2f}',
            'rtt_p99_ms': f'{percentile(rtts, 99) * 1e3:.2f}',
        }


@dataclass
class BusStats:
    frames_tx: int = 0
    frames_rx: int = 0
    malformed_frames: int = 0  # ACK ids whose payload does not decode
    garbage_lines: int = 0  # interface-level junk (bad SLCAN lines, undecodable bytes)
    foreign_frames: int = 0  # valid CAN frames that are not PowerCube ACKs
    unmatched_acks: int = 0  # ACKs that arrived when no request waited for them
    rx_errors: int = 0
    link_losses: int = 0  # the interface failed and was dropped
    reconnects: int = 0  # ... and was reopened
    last_error: str = ''

    def as_dict(self) -> dict[str, str]:
        return {k: str(v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class ModuleInfo:
    """What start-up reads from a module (limits are the module's own, in SI units)."""

    module_id: int
    version: int
    serial_no: int
    gear_ratio: float
    inc_per_turn: int
    min_pos_rad: float
    max_pos_rad: float
    max_vel_radps: float
    max_acc_radps2: float
    max_cur_a: float
    state: ModuleState
    config_word: int = 0


@dataclass(frozen=True)
class PosState:
    """One poll sample from PosStateDio (0x62)."""

    module_id: int
    position_rad: float
    short_state: int
    dio: int

    @property
    def not_ready(self) -> bool:
        return bool(self.short_state & ShortState.NOT_READY)

    @property
    def moving(self) -> bool:
        return bool(self.short_state & ShortState.MOTION)

    @property
    def ramp_end(self) -> bool:
        return bool(self.short_state & ShortState.RAMP_END)


class _Pending:
    __slots__ = ('event', 'ack', 't_sent')

    def __init__(self) -> None:
        self.event = threading.Event()
        self.ack: Ack | None = None
        self.t_sent = 0.0


Key = tuple[int, int, int | None]


class PowerCubeBus:
    """Request/response access to PowerCube modules on one CAN bus."""

    def __init__(self, config: BusConfig,
                 bus_factory: Callable[[BusConfig], can.BusABC] | None = None) -> None:
        self.config = config
        self._factory = bus_factory or _open_python_can
        self._bus: can.BusABC | None = None
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._pending: dict[Key, _Pending] = {}
        self._key_locks: dict[Key, threading.RLock] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._opened = False
        self._two_read_poll: set[int] = set()
        self.stats = BusStats()
        self.module_stats: dict[int, ModuleLinkStats] = collections.defaultdict(ModuleLinkStats)

    # -- lifecycle -----------------------------------------------------------------------------
    def open(self) -> None:
        if self._bus is not None:
            return
        try:
            self._bus = self._factory(self.config)
        except (can.CanError, OSError, ValueError) as exc:
            raise PowerCubeBusError(
                f'cannot open CAN {self.config.interface}:{self.config.channel}: {exc}') from exc
        self._opened = True
        self._stop.clear()
        self._thread = threading.Thread(target=self._rx_loop, name='powercube-rx', daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the receiver and shut the interface down; safe to call twice."""
        self._stop.set()
        self._opened = False
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0 + self.config.slcan_sleep_after_open_s)
        with self._send_lock:
            bus, self._bus = self._bus, None
        _shutdown(bus)

    def __enter__(self) -> PowerCubeBus:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        """open() succeeded and close() has not been called (the link may be down)."""
        return self._opened

    @property
    def link_up(self) -> bool:
        """The interface is there now; False while it is being reopened."""
        return self._bus is not None

    # -- link ----------------------------------------------------------------------------------
    def _drop_link(self, reason: str) -> None:
        with self._send_lock:
            bus, self._bus = self._bus, None
        self.stats.link_losses += 1
        self.stats.last_error = f'link lost: {reason}'
        _shutdown(bus)

    def _reopen(self) -> bool:
        try:
            bus = self._factory(self.config)
        except (can.CanError, OSError, ValueError) as exc:
            self.stats.last_error = f'reopen: {exc}'
            return False
        if self._stop.is_set():      # closed while the interface was coming up
            _shutdown(bus)
            return False
        with self._send_lock:
            self._bus = bus
        self.stats.reconnects += 1
        return True

    # -- receive -------------------------------------------------------------------------------
    def _rx_loop(self) -> None:
        backoff = self.config.reconnect_min_s
        while not self._stop.is_set():
            bus = self._bus
            if bus is None:
                if self._reopen():
                    backoff = self.config.reconnect_min_s
                else:
                    self._stop.wait(backoff)
                    backoff = min(2.0 * backoff, self.config.reconnect_max_s)
                continue
            try:
                msg = bus.recv(timeout=0.05)
            except can.CanOperationError as exc:
                if isinstance(exc.__cause__, OSError):     # the device went away
                    self._drop_link(f'recv: {exc.__cause__}')
                    continue
                if isinstance(exc.__cause__, UnicodeDecodeError):
                    # python-can's slcan keeps undecodable bytes in its line buffer; drop them.
                    # Clear just that line (a private attribute; flush() would also drop the
                    # replies queued behind it).
                    self.stats.garbage_lines += 1
                    line = getattr(bus, '_buffer', None)
                    if isinstance(line, bytearray):
                        line.clear()
                    else:
                        try:
                            bus.flush()
                        except (can.CanError, OSError, AttributeError):
                            pass
                    continue
                self.stats.rx_errors += 1
                self.stats.last_error = f'recv: {exc}'
                self._stop.wait(0.05)
                continue
            except (ValueError, IndexError, KeyError) as exc:  # a malformed SLCAN line
                self.stats.garbage_lines += 1
                self.stats.last_error = f'garbage: {exc}'
                continue
            except OSError as exc:
                self._drop_link(f'recv: {exc}')
                continue
            except (AttributeError, TypeError) as exc:
                self.stats.rx_errors += 1
                self.stats.last_error = f'recv: {exc}'
                self._stop.wait(0.05)
                continue
            if msg is not None:
                self._on_message(msg)

    def _on_message(self, msg: can.Message) -> None:
        self.stats.frames_rx += 1
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd:
            self.stats.foreign_frames += 1
            return
        if not is_ack_id(msg.arbitration_id):
            self.stats.foreign_frames += 1
            return
        try:
            ack = decode_ack(msg.arbitration_id, bytes(msg.data))
        except PowerCubeProtocolError as exc:
            self.stats.malformed_frames += 1
            self.stats.last_error = str(exc)
            return
        with self._lock:
            pending = self._pending.get(ack.key)
        if pending is None or pending.event.is_set():
            self.stats.unmatched_acks += 1
            return
        rtt = time.monotonic() - pending.t_sent
        mstats = self.module_stats[ack.module_id]
        mstats.replies += 1
        mstats.last_rtt_s = rtt
        mstats.rtts_s.append(rtt)
        pending.ack = ack
        pending.event.set()

    # -- send ----------------------------------------------------------------------------------
    def _send(self, frame: Frame) -> None:
        bus = self._bus
        if bus is None:
            raise PowerCubeBusError('CAN interface lost, reopening' if self._opened
                                    else 'CAN bus is not open')
        msg = can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                          is_extended_id=False)
        try:
            with self._send_lock:
                bus.send(msg, timeout=self.config.send_timeout_s)
        except (can.CanError, OSError, ValueError) as exc:
            self.stats.last_error = f'send: {exc}'
            raise PowerCubeBusError(f'send 0x{frame.arbitration_id:03X}: {exc}') from exc
        self.stats.frames_tx += 1

    def _key_lock(self, key: Key) -> threading.RLock:
        with self._lock:
            lock = self._key_locks.get(key)
            if lock is None:
                lock = self._key_locks[key] = threading.RLock()
            return lock

    def broadcast(self, command: Command, payload: bytes = b'') -> None:
        self._send(encode_broadcast(command, payload))

    def request(self, frame: Frame, timeout_s: float | None = None,
                retries: int | None = None) -> Ack:
        """Send `frame` and return its ACK; PowerCubeTimeout after 1 + retries attempts."""
        return self.request_many([frame], timeout_s, retries, raise_first=True)[0]

    def request_many(self, frames: Sequence[Frame], timeout_s: float | None = None,
                     retries: int | None = None,
                     raise_first: bool = False) -> list[Ack | PowerCubeError]:
        """Send every frame, then wait for every ACK; retry the ones that timed out.

        Returns one ACK or PowerCubeError per frame, in order (or raises the first error when
        `raise_first`). Frames must have distinct keys.
        """
        timeout_s = self.config.reply_timeout_s if timeout_s is None else timeout_s
        retries = self.config.retries if retries is None else retries
        keys = [request_key(f) for f in frames]
        if any(k is None for k in keys) or len(set(keys)) != len(keys):
            raise ValueError('request_many needs addressed frames with distinct keys')
        locks = [self._key_lock(k) for k in sorted(keys, key=repr)]
        for lock in locks:
            lock.acquire()
        try:
            results: list[Ack | PowerCubeError | None] = [None] * len(frames)
            todo = list(range(len(frames)))
            for attempt in range(retries + 1):
                pendings = {}
                for i in todo:
                    p = _Pending()
                    with self._lock:
                        self._pending[keys[i]] = p
                    mstats = self.module_stats[keys[i][0]]
                    mstats.requests += 1
                    if attempt:
                        mstats.retries += 1
                    p.t_sent = time.monotonic()
                    try:
                        self._send(frames[i])
                    except PowerCubeBusError as exc:
                        results[i] = exc
                        continue
                    pendings[i] = p
                deadline = time.monotonic() + timeout_s
                for p in pendings.values():
                    p.event.wait(max(0.0, deadline - time.monotonic()))
                with self._lock:
                    for i in todo:
                        self._pending.pop(keys[i], None)
                still = []
                for i, p in pendings.items():
                    if p.ack is not None:
                        results[i] = p.ack
                    else:
                        self.module_stats[keys[i][0]].timeouts += 1
                        still.append(i)
                todo = still
                if not todo:
                    break
            for i in todo:
                module_id, command, sub = keys[i]
                what = f'0x{command:02X}' + (f'/0x{sub:02X}' if sub is not None else '')
                results[i] = PowerCubeTimeout(
                    f'module {module_id}: no reply to {what} after {retries + 1} attempts '
                    f'of {timeout_s * 1e3:.0f} ms')
        finally:
            for lock in reversed(locks):
                lock.release()
        if raise_first:
            for r in results:
                if isinstance(r, PowerCubeError):
                    raise r
        return results  # type: ignore[return-value]

    # -- module operations ---------------------------------------------------------------------
    def get(self, module_id: int, param: int, timeout_s: float | None = None):
        ack = self.request(encode_get(module_id, param), timeout_s)
        if not isinstance(ack, ParamValue):
            raise PowerCubeProtocolError(f'module {module_id}: unexpected reply {ack!r}')
        return ack.value

    def set(self, module_id: int, param: int, value: float | int) -> None:
        ack = self.request(encode_set(module_id, param, value))
        if not isinstance(ack, SetAck) or not ack.ok:
            raise PowerCubeDeviceStateError(
                f'module {module_id} refused to set parameter 0x{param:02X}')

    def command(self, module_id: int, command: Command, timeout_s: float | None = None) -> None:
        ack = self.request(encode_command(module_id, command), timeout_s)
        if not isinstance(ack, CommandAck):
            raise PowerCubeProtocolError(f'module {module_id}: unexpected reply {ack!r}')

    def reset(self, module_id: int) -> None:
        self.command(module_id, Command.RESET)

    def home(self, module_id: int) -> None:
        self.command(module_id, Command.HOME)

    def halt(self, module_id: int) -> None:
        self.command(module_id, Command.HALT)

    def state(self, module_id: int) -> ModuleState:
        return decode_state(int(self.get(module_id, Param.CUBE_STATE)))

    def ping(self, module_id: int, timeout_s: float = 0.1) -> int | None:
        """The module's firmware version, or None if it does not answer (discovery)."""
        try:
            return int(self.request(encode_get(module_id, Param.DEF_VERSION), timeout_s,
                                    retries=1).value)  # type: ignore[union-attr]
        except PowerCubeError:
            return None

    def discover(self, module_ids: Iterable[int], timeout_s: float = 0.1,
                 window_s: float = 0.0) -> dict[int, int]:
        """Version of each configured module that answers. Those that do not are asked again
        until `window_s` has passed since the first ask: a module still booting, or a host busy
        starting its other processes, misses a ping or two."""
        ids = list(module_ids)
        found: dict[int, int] = {}
        deadline = time.monotonic() + window_s
        while True:
            for module_id in ids:
                if module_id not in found:
                    version = self.ping(module_id, timeout_s)
                    if version is not None:
                        found[module_id] = version
            if len(found) == len(ids) or time.monotonic() >= deadline:
                return found

    def read_identity(self, module_id: int) -> tuple[int, int]:
        """(firmware version, Config word), by reads only: safe before the module is checked."""
        return int(self.get(module_id, Param.DEF_VERSION)), int(self.get(module_id,
                                                                          Param.CONFIG))

    def set_two_read_poll(self, module_id: int, two_reads: bool) -> None:
        """Poll this module by position and state word (firmware without PosStateDio)."""
        if two_reads:
            self._two_read_poll.add(module_id)
        else:
            self._two_read_poll.discard(module_id)

    def enable_watchdog(self, module_id: int) -> int:
        """Set WATCHDOG_ENABLE in the module's Config word; returns the new word."""
        word = int(self.get(module_id, Param.CONFIG)) | CONFIG_WATCHDOG_ENABLE
        self.set(module_id, Param.CONFIG, word)
        return word

    def start_move(self) -> None:
        """Release the motions SYNC_MOTION modules hold."""
        self.broadcast(Command.START_MOVE)

    def read_info(self, module_id: int) -> ModuleInfo:
        """Reset, then read version, serial, gear ratio and limits (start-up)."""
        self.reset(module_id)
        g = lambda p: self.get(module_id, p)  # noqa: E731
        return ModuleInfo(
            module_id=module_id, version=int(g(Param.DEF_VERSION)),
            serial_no=int(g(Param.DEF_SERIAL_NO)), gear_ratio=float(g(Param.DEF_GEAR_RATIO)),
            inc_per_turn=int(g(Param.DEF_INC_PER_TURN)),
            min_pos_rad=float(g(Param.MIN_POS)), max_pos_rad=float(g(Param.MAX_POS)),
            max_vel_radps=float(g(Param.MAX_VEL)), max_acc_radps2=float(g(Param.MAX_ACC)),
            max_cur_a=float(g(Param.MAX_CUR)), state=self.state(module_id),
            config_word=int(g(Param.CONFIG)))

    def ramp_move(self, module_id: int, target_rad: float, vel_radps: float,
                  acc_radps2: float) -> MotionAck:
        """Ramp profile first (TargetVel, TargetAcc), then FRAMP with the extended ACK."""
        for name, v in (('target', target_rad), ('velocity', vel_radps),
                        ('acceleration', acc_radps2)):
            if not math.isfinite(v):
                raise ValueError(f'{name} must be finite, got {v}')
        self.set(module_id, Param.TARGET_VEL, vel_radps)
        self.set(module_id, Param.TARGET_ACC, acc_radps2)
        ack = self.request(encode_motion(module_id, MotionMode.FRAMP_ACK, target_rad))
        if not isinstance(ack, MotionAck):
            raise PowerCubeProtocolError(f'module {module_id}: unexpected reply {ack!r}')
        if ack.short_state is not None and ack.short_state & ShortState.NOT_READY:
            raise PowerCubeDeviceStateError(f'module {module_id} is not ready for motion')
        return ack

    def poll(self, module_ids: Sequence[int],
             timeout_s: float | None = None) -> dict[int, PosState | PowerCubeError]:
        """One pipelined read of every module: PosStateDio, or position and state word for
        the modules set to two reads (their short state is made from the state word)."""
        frames, owners = [], []
        for m in module_ids:
            params = ((Param.ACT_POS, Param.CUBE_STATE) if m in self._two_read_poll
                      else (Param.POS_STATE_DIO,))
            for p in params:
                frames.append(encode_get(m, p))
                owners.append(m)
        replies: dict[int, list] = collections.defaultdict(list)
        for m, r in zip(owners, self.request_many(frames, timeout_s)):
            replies[m].append(r)
        out: dict[int, PosState | PowerCubeError] = {}
        for m in module_ids:
            rs = replies[m]
            error = next((r for r in rs if isinstance(r, PowerCubeError)), None)
            if error is not None:
                out[m] = error
            elif len(rs) == 1 and isinstance(rs[0], ParamValue) \
                    and isinstance(rs[0].value, tuple):
                pos, state, dio = rs[0].value
                out[m] = PosState(m, float(pos), int(state), int(dio))
            elif len(rs) == 2 and all(isinstance(r, ParamValue) for r in rs):
                out[m] = PosState(m, float(rs[0].value),
                                  short_state_from_word(int(rs[1].value)), 0)
            else:
                out[m] = PowerCubeProtocolError(f'module {m}: unexpected reply {rs!r}')
        return out

    def read_states(self, module_ids: Sequence[int]) -> dict[int, ModuleState | PowerCubeError]:
        frames = [encode_get(m, Param.CUBE_STATE) for m in module_ids]
        out: dict[int, ModuleState | PowerCubeError] = {}
        for m, r in zip(module_ids, self.request_many(frames)):
            if isinstance(r, ParamValue) and isinstance(r.value, int):
                out[m] = decode_state(r.value)
            elif isinstance(r, PowerCubeError):
                out[m] = r
            else:
                out[m] = PowerCubeProtocolError(f'module {m}: unexpected reply {r!r}')
        return out

    def send_watchdog(self) -> None:
        self.broadcast(Command.WATCHDOG)

CONFIG_WATCHDOG_ENABLE = 0x1000000


def short_state_from_word(word: int) -> int:
    """The short state byte PosStateDio would carry, from a full state word."""
    flags = [(StateFlag.ERROR | StateFlag.HALTED, ShortState.NOT_READY),
             (StateFlag.MOTION, ShortState.MOTION), (StateFlag.RAMP_END, ShortState.RAMP_END),
             (StateFlag.INPROGRESS, ShortState.INPROGRESS)]
    return int(sum(short for state, short in flags if word & state))


def _shutdown(bus: can.BusABC | None) -> None:
    if bus is None:
        return
    try:
        bus.shutdown()
    except (can.CanError, OSError, ValueError):
        # slcan writes 'C' before closing its port; on a vanished adapter that write fails
        # and the port is left open until the bus object happens to be collected
        port = getattr(bus, 'serialPortOrig', None)
        if port is not None:
            try:
                port.close()
            except (OSError, ValueError):
                pass


def _open_python_can(config: BusConfig) -> can.BusABC:
    kwargs: dict = {}
    if config.interface == 'slcan':
        # The emulator's pty is ready at once; a real USB adapter needs the default 2 s.
        kwargs['sleep_after_open'] = config.slcan_sleep_after_open_s
        kwargs['timeout'] = 0.01
    return can.Bus(interface=config.interface, channel=config.channel, bitrate=config.bitrate,
                   **kwargs)
