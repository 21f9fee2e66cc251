"""The arm's safety logic without ROS: clutch interlock, motion gating, faults, e-stop.

Per clutched joint the interlock runs engaged -> disengaging (energise the solenoid, wait for
the pin sensor to read unlocked) -> compliant -> reengaging (release the solenoid; the spring
pin only drops in once the torsion spring has brought the joint back to the lock angle, so wait
for the sensor to read locked, then re-sync the module position) -> engaged. Motion for a joint
is refused unless its clutch is confirmed engaged, the module is homed and healthy, no fault is
latched and the e-stop is released. A module that stops answering or reports ERROR is halted
together with all others and reported until `recover()`.

The e-stop latch holds the magnet and the clutches as it found them: while it is latched every
request to change either is refused. Letting go of the door or opening a clutch under an e-stop
would hand the arm to the door and the return springs while nothing else may move.

The grasp: the magnet is an output; an optional contact sensor on the magnet face (an input
pin, HIGH = plate held) is the only thing that can tell a held plate from a released one while
the clutches are open (the encoders then see nothing). With it, `set_magnet(True)` succeeds only
once contact is confirmed and a loss of contact while the magnet is on is counted as a
breakaway; without it (`grasp_sensor_pin` None) attachment is reported as unconfirmable.

The controller is given its transport (a PowerCubeBus-like `bus`, a FirmataLink-like `io`) and
its clock from outside, so it runs unchanged against fakes in unit tests.
"""

from __future__ import annotations

import enum
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from clutch_arm_driver.module_check import POLL_POSITION_AND_STATE, ModuleCheck, check_module
from clutch_arm_driver.powercube_bus import ModuleInfo, PosState
from clutch_arm_driver.powercube_codec import (
    Command,
    ModuleState,
    PowerCubeDeviceStateError,
    PowerCubeError,
    PowerCubeTimeout,
    StateFlag,
)


class ClutchState(enum.Enum):
    ENGAGED = 'engaged'
    DISENGAGING = 'disengaging'
    COMPLIANT = 'compliant'
    REENGAGING = 'reengaging'


class CommandRefused(Exception):
    """A request the controller will not execute; the message is the reason."""


@dataclass(frozen=True)
class JointConfig:
    name: str
    module_id: int
    min_pos_rad: float
    max_pos_rad: float
    max_vel_radps: float
    max_acc_radps2: float
    solenoid_pin: int | None = None  # None: the joint has no clutch
    lock_sensor_pin: int | None = None

    @property
    def clutched(self) -> bool:
        return self.solenoid_pin is not None


@dataclass(frozen=True)
class ControllerConfig:
    joints: tuple[JointConfig, ...]
    magnet_pin: int
    encoder_sees_joint_when_free: bool = False
    home_on_activate: bool = True
    homing_timeout_s: float = 15.0
    pin_confirm_timeout_s: float = 1.0
    reengage_timeout_s: float = 2.0
    lock_tolerance_rad: float = math.radians(1.0)
    silent_after_failures: int = 3
    state_word_every_n: int = 10
    poll_rate_hz: float = 100.0
    watchdog_period_s: float = 0.0
    min_move_vel_radps: float = 0.05
    motion_settle_timeout_s: float = 2.0
    bus_silent_timeout_s: float = 1.0
    discovery_timeout_s: float = 1.0
    grasp_sensor_pin: int | None = None   # None: no grasp-contact sensor
    grasp_confirm_timeout_s: float = 0.5


@dataclass
class ModuleHealth:
    info: ModuleInfo | None = None
    sample: PosState | None = None
    state: ModuleState | None = None
    responding: bool = False
    consecutive_failures: int = 0
    fault: str = ''
    last_error: str = ''
    target_rad: float = math.nan
    last_reply_t: float = -math.inf
    check: ModuleCheck | None = None


@dataclass
class ControllerStats:
    polls: int = 0
    poll_overruns: int = 0
    commands_accepted: int = 0
    commands_refused: int = 0
    last_refusal: str = ''
    trajectories_cut: int = 0      # trajectories whose later points were dropped (see follow)
    faults: int = 0
    clutch_transitions: int = 0
    grasp_losses: int = 0          # contact lost while the magnet was on (breakaway)
    grasp_unconfirmed: int = 0     # set_magnet(True) without contact within the timeout
    e_stop_refusals: int = 0       # magnet or clutch changes refused while the e-stop latched
    watchdog_refreshes: int = 0    # module watchdog broadcasts sent
    watchdog_refresh_failures: int = 0

    def as_dict(self) -> dict[str, str]:
        return {k: str(v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class JointSample:
    names: tuple[str, ...]
    positions_rad: tuple[float, ...]
    velocities_radps: tuple[float, ...] = field(default=())


class ArmController:
    def __init__(self, bus, io, config: ControllerConfig, *,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep,
                 log: Callable[[str], None] = lambda _msg: None) -> None:
        self.bus = bus
        self.io = io
        self.config = config
        self.clock = clock
        self.sleep = sleep
        self.log = log
        self.joints: dict[str, JointConfig] = {j.name: j for j in config.joints}
        self.health: dict[str, ModuleHealth] = {j.name: ModuleHealth() for j in config.joints}
        self.clutch: dict[str, ClutchState] = {
            j.name: ClutchState.ENGAGED for j in config.joints if j.clutched}
        self.clutch_reason: dict[str, str] = {name: '' for name in self.clutch}
        self.lock_angle_rad: dict[str, float] = {name: math.nan for name in self.clutch}
        self.e_stopped = False
        self.active = False
        self.magnet_on = False
        self._grasp_seen: bool | None = None   # last sensor reading the tracker saw
        self.stats = ControllerStats()
        self._lock = threading.RLock()
        self._clutch_op = threading.Lock()  # one clutch transition at a time
        self._poll_thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._last_watchdog = -math.inf
        self.on_fault: Callable[[str, str], None] | None = None
        # the rest of a multi-point trajectory: (monotonic start, targets, segment duration)
        self._segments: list[tuple[float, dict[str, float], float]] = []

    # -- start-up ------------------------------------------------------------------------------
    def start_up(self) -> None:
        """Discover and reset every module, read its limits, bring the clutches to a known state.

        Raises PowerCubeError if a configured module does not answer (configure fails).
        """
        ids = [j.module_id for j in self.config.joints]
        found = self.bus.discover(ids, window_s=self.config.discovery_timeout_s)
        missing = [f'{j.name} (id {j.module_id})' for j in self.config.joints
                   if j.module_id not in found]
        if missing:
            raise PowerCubeTimeout(f'modules not answering within '
                                   f'{self.config.discovery_timeout_s:.2f} s: '
                                   + ', '.join(missing))
        refusals = []
        for j in self.config.joints:
            version, word = self.bus.read_identity(j.module_id)
            check = check_module(j.module_id, version, word,
                                 watchdog_period_s=self.config.watchdog_period_s)
            self.health[j.name].check = check
            if check.refusal:
                refusals.append(f'{j.name}: {check.refusal}')
        if refusals:
            raise PowerCubeDeviceStateError('; '.join(refusals))
        for j in self.config.joints:
            check = self.health[j.name].check
            self.bus.set_two_read_poll(j.module_id, check.poll == POLL_POSITION_AND_STATE)
            for note in check.notes:
                self.log(f'{j.name}: module {j.module_id}: {note}')
            if check.enable_watchdog:
                self.bus.enable_watchdog(j.module_id)
            info = self.bus.read_info(j.module_id)
            h = self.health[j.name]
            h.info, h.state, h.responding = info, info.state, True
            h.last_reply_t = self.clock()
            h.fault, h.consecutive_failures = '', 0
        if refusal := self._io_refusal():
            raise CommandRefused(refusal)
        if unheard := self.unheard_pin_sensors(list(self.clutch)):
            raise CommandRefused('the I/O bridge has not reported the pin sensor of '
                                 + ', '.join(unheard))
        for j in self.config.joints:
            if j.clutched:
                self.io.digital_write(j.solenoid_pin, False)
        self.io.digital_write(self.config.magnet_pin, False)
        deadline = self.clock() + self.config.pin_confirm_timeout_s
        while not self.all_pins_locked() and self.clock() < deadline:
            self.sleep(0.01)
        for name in self.clutch:
            locked = self.pin_locked(name) is True
            self.clutch[name] = ClutchState.ENGAGED if locked else ClutchState.COMPLIANT
            self.clutch_reason[name] = '' if locked else 'pin not locked at start-up'
            if self.pin_locked(name) is False:   # heard unlocked: hold it out, defined
                self.io.digital_write(self.joints[name].solenoid_pin, True)

    def joint_limits(self, name: str) -> tuple[float, float]:
        """Parameter limits intersected with the module's own soft limits."""
        j, info = self.joints[name], self.health[name].info
        lo, hi = j.min_pos_rad, j.max_pos_rad
        if info is not None:
            lo, hi = max(lo, info.min_pos_rad), min(hi, info.max_pos_rad)
        return lo, hi

    def activate(self) -> None:
        """Allow motion; home the modules that are not homed (if configured)."""
        if self.config.home_on_activate:
            ok, reason = self.home(only_unhomed=True)
            if not ok:
                raise CommandRefused(f'homing failed: {reason}')
        with self._lock:
            self.active = True

    def deactivate(self) -> None:
        """Stop motion and refuse new commands (the modules hold position)."""
        with self._lock:
            self.active = False
        self._halt_and_reset()

    # -- polling -------------------------------------------------------------------------------
    def start_polling(self) -> None:
        if self._poll_thread is None:
            self._stop.clear()
            self._poll_thread = threading.Thread(target=self._poll_loop, name='arm-poll',
                                                 daemon=True)
            self._poll_thread.start()

    def stop_polling(self) -> None:
        self._stop.set()
        thread, self._poll_thread = self._poll_thread, None
        if thread is not None:
            thread.join(timeout=2.0)

    def _poll_loop(self) -> None:
        period = 1.0 / self.config.poll_rate_hz
        next_t = self.clock()
        while not self._stop.is_set():
            try:
                self.poll_once()
            except Exception as exc:  # a bug must not silently end polling
                self.log(f'poll failed: {exc!r}')
            next_t += period
            now = self.clock()
            if next_t < now:
                self.stats.poll_overruns += 1
                next_t = now
            self._stop.wait(max(0.0, next_t - now))

    def poll_once(self) -> None:
        """Read every module once, update health, react to faults."""
        names = [j.name for j in self.config.joints]
        ids = [self.joints[n].module_id for n in names]
        self.track_grasp()
        results = self.bus.poll(ids)
        now = self.clock()
        self.stats.polls += 1
        need_state = self.stats.polls % max(1, self.config.state_word_every_n) == 0
        # One module silent while its peers answer is that module; the whole bus silent may
        # also be this host starved of CPU, so that verdict waits for `bus_silent_timeout_s`.
        peers_answer = any(isinstance(r, PosState) for r in results.values())
        for name, mid in zip(names, ids):
            r = results[mid]
            h = self.health[name]
            if isinstance(r, PosState):
                h.sample, h.responding, h.consecutive_failures = r, True, 0
                h.last_reply_t = now
                if r.not_ready:
                    need_state = True
                continue
            h.consecutive_failures += 1
            h.last_error = str(r)
            if not h.responding:
                continue
            silent_s = now - h.last_reply_t
            if (peers_answer and h.consecutive_failures >= self.config.silent_after_failures) \
                    or silent_s >= self.config.bus_silent_timeout_s:
                h.responding = False
                self._fault(name, f'module {mid} not responding for {silent_s:.2f} s: {r}')
        if need_state:
            alive = [(n, self.joints[n].module_id) for n in names if self.health[n].responding]
            states = self.bus.read_states([mid for _, mid in alive])
            for name, mid in alive:
                s = states[mid]
                if isinstance(s, ModuleState):
                    self.health[name].state = s
                    if s.faulted and not self.health[name].fault:
                        self._fault(name, f'module {mid} reports ' + '|'.join(s.names()))
        self._advance_trajectory(now)   # after the fault checks: a fault drops the rest
        if self.config.watchdog_period_s > 0:
            now = self.clock()
            if now - self._last_watchdog >= self.config.watchdog_period_s:
                self._last_watchdog = now
                try:
                    self.bus.send_watchdog()
                    self.stats.watchdog_refreshes += 1
                except PowerCubeError as exc:
                    self.stats.watchdog_refresh_failures += 1
                    self.log(f'watchdog broadcast failed: {exc}')

    def _fault(self, name: str, reason: str) -> None:
        """Latch a module fault: halt every module, keep reporting until recover()."""
        with self._lock:
            if self.health[name].fault:
                return
            self.health[name].fault = reason
            self.stats.faults += 1
        self.log(f'FAULT {name}: {reason}; halting all modules')
        self._halt_all()
        if self.on_fault is not None:
            self.on_fault(name, reason)

    def _halt_all(self) -> list[str]:
        self._drop_segments('halted')
        errors = []
        try:
            self.bus.broadcast(Command.HALT)
        except PowerCubeError as exc:
            errors.append(str(exc))
        for j in self.config.joints:
            if not self.health[j.name].responding:
                continue
            try:
                self.bus.halt(j.module_id)
            except PowerCubeError as exc:
                errors.append(f'{j.name}: {exc}')
        return errors

    def _halt_and_reset(self) -> list[str]:
        errors = self._halt_all()
        if self.e_stopped or self.fault_reason():
            return errors  # stay halted until released / recovered
        for j in self.config.joints:
            if self.health[j.name].responding:
                try:
                    self.bus.reset(j.module_id)
                except PowerCubeError as exc:
                    errors.append(f'{j.name}: {exc}')
        return errors

    # -- queries -------------------------------------------------------------------------------
    def fault_reason(self) -> str:
        return '; '.join(f'{n}: {h.fault}' for n, h in self.health.items() if h.fault)

    def io_ready(self) -> bool:
        """The I/O bridge is connected and set up (FirmataLink.ready)."""
        return bool(getattr(self.io, 'ready', getattr(self.io, 'connected', True)))

    def _io_refusal(self) -> str:
        if self.io_ready():
            return ''
        status = getattr(self.io, 'status', None)
        return 'I/O bridge ' + (status() if callable(status) else 'disconnected')

    def pin_locked(self, name: str) -> bool | None:
        """The lock sensor: None when it has not been heard (bridge down or not set up)."""
        pin = self.joints[name].lock_sensor_pin
        if pin is None or not self.io_ready():
            return None
        level = self.io.digital_read(pin)
        return None if level is None else bool(level)

    def unheard_pin_sensors(self, names: Sequence[str]) -> list[str]:
        """The named clutched joints whose lock sensor the bridge has not reported."""
        return [f'{n} (D{self.joints[n].lock_sensor_pin})' for n in names
                if self.pin_locked(n) is None]

    def all_pins_locked(self) -> bool:
        return all(self.pin_locked(n) is True for n in self.clutch)

    def clutch_engaged(self) -> bool:
        """True only when every clutch is confirmed engaged and every pin sensor reads locked."""
        return all(s is ClutchState.ENGAGED for s in self.clutch.values()) \
            and self.all_pins_locked()

    def sample(self) -> JointSample:
        """Joint positions for /joint_states: NaN when unknown, never a stale number."""
        names, positions = [], []
        for j in self.config.joints:
            h = self.health[j.name]
            pos = math.nan
            if h.sample is not None and h.responding:
                pos = h.sample.position_rad
            if h.state is not None and not h.state.homed:
                pos = math.nan   # not referenced yet (homing pending or running): unknown
            if j.clutched and self.clutch[j.name] is not ClutchState.ENGAGED \
                    and not self.config.encoder_sees_joint_when_free:
                pos = math.nan
            names.append(j.name)
            positions.append(pos)
        return JointSample(tuple(names), tuple(positions))

    # -- motion --------------------------------------------------------------------------------
    def _refuse(self, reason: str) -> None:
        self.stats.commands_refused += 1
        self.stats.last_refusal = reason
        raise CommandRefused(reason)

    def _check_can_move(self, name: str) -> None:
        if not self.active:
            self._refuse('driver is not active')
        if self.e_stopped:
            self._refuse('e-stop is latched')
        fault = self.fault_reason()
        if fault:
            self._refuse(f'fault latched ({fault}); call /arm/recover')
        if name not in self.joints:
            self._refuse(f'unknown joint {name!r}')
        j, h = self.joints[name], self.health[name]
        if not h.responding:
            self._refuse(f'{name}: module {j.module_id} not responding')
        if j.clutched:
            state = self.clutch[name]
            if state is not ClutchState.ENGAGED:
                self._refuse(f'{name}: clutch is {state.value}, not engaged')
            if not self.pin_locked(name):
                self._refuse(f'{name}: pin sensor does not read locked')

    def _check_targets(self, targets: Mapping[str, float]) -> None:
        if not targets:
            self._refuse('no joints in the command')
        for name, target in targets.items():
            self._check_can_move(name)
            if not isinstance(target, (int, float)) or not math.isfinite(target):
                self._refuse(f'{name}: target {target!r} is not a finite number')
            lo, hi = self.joint_limits(name)
            if not lo <= target <= hi:
                self._refuse(f'{name}: target {target:.4f} rad outside [{lo:.4f}, {hi:.4f}]')
            h = self.health[name]
            if h.state is not None and not h.state.homed:
                self._refuse(f'{name}: module not homed')

    def follow(self, points: Sequence[tuple[float, Mapping[str, float]]]) -> None:
        """Ramp through the points of a trajectory: (time_from_start_s, {joint: target_rad}).

        Every point is checked before anything moves. The first ramp starts now and reaches
        its point at about its time; each later ramp starts when the one before is due, so
        the arm passes through (near) every point. A new command, a refusal on the way (a
        clutch opened, e-stop, fault) or a halt drops the points not yet started.
        """
        if not points:
            self._refuse('trajectory has no points')
        previous_t = 0.0
        for i, (t, targets) in enumerate(points):
            if not math.isfinite(t) or t < 0:
                self._refuse(f'point {i}: time_from_start {t!r} is not finite and >= 0')
            if i and t <= previous_t:
                self._refuse(f'point {i}: time_from_start {t:.3f} s does not increase')
            previous_t = t
            self._check_targets(targets)
        now = self.clock()
        t_first, first = points[0]
        self.move(first, t_first or None)   # drops (and counts) what is left of the last one
        segments = [(now + t_prev, dict(targets), t - t_prev)
                    for (t_prev, _), (t, targets) in zip(points, points[1:])]
        with self._lock:
            self._segments = segments

    def _drop_segments(self, why: str) -> None:
        with self._lock:
            dropped, self._segments = self._segments, []
        if dropped:
            self.stats.trajectories_cut += 1
            self.log(f'trajectory cut, {len(dropped)} point(s) dropped: {why}')

    def _advance_trajectory(self, now: float) -> None:
        with self._lock:
            if not self._segments or self._segments[0][0] > now:
                return
            _, targets, duration_s = self._segments.pop(0)
        try:
            self.move(targets, duration_s, keep_trajectory=True)
        except CommandRefused as exc:
            self._drop_segments(str(exc))

    @property
    def trajectory_points_pending(self) -> int:
        return len(self._segments)

    def move(self, targets: Mapping[str, float], duration_s: float | None = None, *,
             keep_trajectory: bool = False) -> None:
        """Ramp each named joint to its target (rad); all-or-nothing checks first.

        `duration_s` > 0 slows the moves so they take about that long (never faster than the
        velocity limit allows). A move replaces what is left of a trajectory (see `follow`).
        """
        if not keep_trajectory:
            self._drop_segments('replaced by a new command')
        self._check_targets(targets)
        if duration_s is not None and (not math.isfinite(duration_s) or duration_s < 0):
            self._refuse(f'duration {duration_s!r} is not a finite, non-negative number')
        plan = []
        for name, target in targets.items():
            j, h = self.joints[name], self.health[name]
            vel, acc = j.max_vel_radps, j.max_acc_radps2
            if h.info is not None:
                vel, acc = min(vel, h.info.max_vel_radps), min(acc, h.info.max_acc_radps2)
            current = h.sample.position_rad if h.sample is not None else math.nan
            if duration_s and math.isfinite(current):
                distance = abs(target - current)
                # trapezoid that reaches `distance` in `duration_s` with acceleration `acc`
                disc = duration_s ** 2 - 4.0 * distance / acc
                needed = acc * (duration_s - math.sqrt(disc)) / 2.0 if disc > 0 else vel
                vel = max(self.config.min_move_vel_radps, min(vel, needed))
            plan.append((name, j.module_id, float(target), vel, acc))
        for name, module_id, target, vel, acc in plan:
            try:
                self.bus.ramp_move(module_id, target, vel, acc)
            except PowerCubeError as exc:
                self._stop_failed_move(exc)
                self._refuse(f'{name}: module {module_id} rejected the move: {exc}; arm halted')
            self.health[name].target_rad = target
        if any(self.health[name].check is not None and self.health[name].check.sync_motion
               for name, *_ in plan):
            try:
                self.bus.start_move()
            except PowerCubeError as exc:
                self._stop_failed_move(exc)
                self._refuse(f'START_MOVE broadcast failed: {exc}; arm halted')
        self.stats.commands_accepted += 1

    def _stop_failed_move(self, exc: PowerCubeError) -> None:
        """A move that failed half-way stops the arm: a joint may have started. Where only
        replies were lost (a timeout) the halt is the driver's own and is reset, or HALTED would
        refuse every later command; a module that stopped answering is the poll's fault to
        latch. A module that refused (its state) stays halted for the poll to judge."""
        if isinstance(exc, PowerCubeTimeout):
            self._halt_and_reset()
        else:
            self._halt_all()

    def home(self, only_unhomed: bool = False) -> tuple[bool, str]:
        """Home the modules (those not HOME_OK if `only_unhomed`) and wait for HOME_OK."""
        if self.e_stopped:
            return False, 'e-stop is latched'
        if self.fault_reason():
            return False, f'fault latched ({self.fault_reason()}); call /arm/recover'
        for name, state in self.clutch.items():
            if state is not ClutchState.ENGAGED:
                return False, f'{name}: clutch is {state.value}; homing needs it engaged'
        todo = []
        for j in self.config.joints:
            try:
                state = self.bus.state(j.module_id)
            except PowerCubeError as exc:
                return False, f'{j.name}: {exc}'
            self.health[j.name].state = state
            if not (only_unhomed and state.homed):
                todo.append(j)
        for j in todo:
            try:
                self.bus.home(j.module_id)
            except PowerCubeError as exc:
                return False, f'{j.name}: HOME failed: {exc}'
        deadline = self.clock() + self.config.homing_timeout_s
        waiting = {j.name: j for j in todo}
        while waiting:
            for name, j in list(waiting.items()):
                try:
                    state = self.bus.state(j.module_id)
                except PowerCubeError as exc:
                    return False, f'{name}: {exc}'
                self.health[name].state = state
                if state.faulted:
                    return False, f'{name}: ERROR while homing ({"|".join(state.names())})'
                if state.homed and state.has(StateFlag.RAMP_END) and not state.moving:
                    del waiting[name]
            if not waiting:
                break
            if self.clock() > deadline:
                return False, ('homing timed out after '
                               f'{self.config.homing_timeout_s:.1f} s: {", ".join(waiting)}')
            self.sleep(0.02)
        return True, f'homed {", ".join(j.name for j in todo) or "nothing (all homed)"}'

    def halt(self) -> tuple[bool, str]:
        """Stop every module now (HALT), then RESET so they hold and accept commands again."""
        errors = self._halt_and_reset()
        return (not errors), ('halted' if not errors else 'halted with errors: '
                              + '; '.join(errors))

    def set_e_stop(self, active: bool) -> None:
        with self._lock:
            changed = active != self.e_stopped
            self.e_stopped = active
        if active:
            self._halt_all()
        elif changed:
            self._halt_and_reset()  # releases HALTED so commands are accepted again

    def _e_stop_refusal(self, request: str) -> str:
        """The reason to refuse `request` (counted) while the e-stop is latched; '' when it is
        released. The node logs it with the reply."""
        with self._lock:
            if not self.e_stopped:
                return ''
            self.stats.e_stop_refusals += 1
        return (f'e-stop is latched: {request} refused; the magnet and the clutches hold '
                'their state until /e_stop is released')

    def recover(self) -> tuple[bool, str]:
        """Back to ready after a fault or a released e-stop, in one call.

        RESET every module and clear the fault latch if all answer; re-engage pins that are out
        (waiting for the springs and the pin sensors as `set_engaged(True)` does); re-home what
        needs it. The magnet is left as it is: whether letting go of the door is safe depends
        on the base, which this driver cannot see.
        """
        if self.e_stopped:
            return False, 'e-stop is latched: release /e_stop before /arm/recover'
        problems = []
        for j in self.config.joints:
            h = self.health[j.name]
            try:
                self.bus.reset(j.module_id)
                state = self.bus.state(j.module_id)
            except PowerCubeError as exc:
                problems.append(f'{j.name}: {exc}')
                continue
            if state.faulted:
                problems.append(f'{j.name}: still {"|".join(state.names())} after RESET')
                continue
            h.state, h.responding, h.consecutive_failures, h.fault = state, True, 0, ''
            h.last_reply_t = self.clock()
        magnet_note = ('; magnet still on (grasp held): release it with '
                       '/arm/gripper/set_attached false once that is safe'
                       if self.magnet_on else '')
        if problems:
            return False, 'recover failed: ' + '; '.join(problems) + magnet_note
        done = 'modules reset'
        if any(s is not ClutchState.ENGAGED for s in self.clutch.values()):
            ok, reason = self.set_engaged(True)
            if not ok:
                return False, f'modules reset, clutches not re-engaged: {reason}{magnet_note}'
            done += f', {reason}'
        ok, reason = self.home(only_unhomed=True)
        if not ok:
            return False, f'{done}, but homing failed: {reason}{magnet_note}'
        return True, f'recovered: {done}{magnet_note}'

    # -- clutch interlock ----------------------------------------------------------------------
    def _any_moving(self, names: Sequence[str]) -> str:
        for name in names:
            s = self.health[name].sample
            if s is not None and s.moving:
                return name
        return ''

    def set_engaged(self, engage: bool) -> tuple[bool, str]:
        request = 'engaging the clutches' if engage else 'disengaging the clutches'
        if refusal := self._e_stop_refusal(request):
            return False, refusal
        if not self._clutch_op.acquire(timeout=0.1):
            return False, 'another clutch transition is in progress'
        try:
            if refusal := self._e_stop_refusal(request):   # latched while we waited
                return False, refusal
            return self._reengage() if engage else self._disengage()
        finally:
            self._clutch_op.release()

    def _wait_pins(self, names: Sequence[str], locked: bool, timeout_s: float) -> list[str]:
        """Wait until every named pin sensor reads `locked`; return those that did not."""
        deadline = self.clock() + timeout_s
        while True:
            pending = [n for n in names if self.pin_locked(n) is not locked]
            if not pending or self.clock() >= deadline:
                return pending
            self.sleep(0.005)

    def _disengage(self) -> tuple[bool, str]:
        names = [n for n, s in self.clutch.items() if s is not ClutchState.COMPLIANT]
        if not names:
            return True, 'already compliant'
        self._drop_segments('clutches disengaging')
        deadline = self.clock() + self.config.motion_settle_timeout_s
        while (moving := self._any_moving(names)) and self.clock() < deadline:
            self.sleep(0.01)  # a ramp that is just finishing is worth waiting for
        if moving:
            return False, f'{moving} is still moving; halt or wait before disengaging'
        if refusal := self._io_refusal():
            return False, refusal
        if unheard := self.unheard_pin_sensors(names):
            return False, ('not energising the solenoids: the I/O bridge has not reported the '
                           'pin sensor of ' + ', '.join(unheard))
        for n in names:
            h = self.health[n]
            self.lock_angle_rad[n] = h.sample.position_rad if h.sample else math.nan
            self.clutch[n] = ClutchState.DISENGAGING
            self.io.digital_write(self.joints[n].solenoid_pin, True)
        self.stats.clutch_transitions += 1
        stuck = self._wait_pins(names, False, self.config.pin_confirm_timeout_s)
        for n in names:
            if n in stuck:  # the pin is still in: the joint is still coupled
                self.io.digital_write(self.joints[n].solenoid_pin, False)
                self.clutch[n] = ClutchState.ENGAGED
                self.clutch_reason[n] = 'pin did not retract'
            else:
                self.clutch[n] = ClutchState.COMPLIANT
                self.clutch_reason[n] = ''
        if stuck:
            return False, (f'pin of {", ".join(stuck)} did not retract within '
                           f'{self.config.pin_confirm_timeout_s:.1f} s (sensor still locked)')
        return True, f'compliant: {", ".join(names)}'

    def _reengage(self) -> tuple[bool, str]:
        names = [n for n, s in self.clutch.items() if s is not ClutchState.ENGAGED]
        if not names:
            return True, 'already engaged'
        if refusal := self._io_refusal():
            return False, refusal
        if self.config.encoder_sees_joint_when_free:
            away = []
            for n in names:
                s, lock = self.health[n].sample, self.lock_angle_rad[n]
                if s is not None and math.isfinite(lock) \
                        and abs(s.position_rad - lock) > self.config.lock_tolerance_rad:
                    away.append(f'{n} is {math.degrees(s.position_rad - lock):+.1f} deg '
                                'from the lock angle')
            if away:
                return False, 'not re-engaging: ' + '; '.join(away)
        for n in names:
            self.clutch[n] = ClutchState.REENGAGING
            self.io.digital_write(self.joints[n].solenoid_pin, False)
        self.stats.clutch_transitions += 1
        not_locked = self._wait_pins(names, True, self.config.reengage_timeout_s)
        for n in names:
            if n in not_locked:  # back to a defined state: pin held out again
                self.io.digital_write(self.joints[n].solenoid_pin, True)
                self.clutch[n] = ClutchState.COMPLIANT
                self.clutch_reason[n] = 'pin did not lock'
                continue
            try:  # re-sync: the module position is valid again from this read on
                pos = self.bus.get(self.joints[n].module_id, 0x3C)
                h = self.health[n]
                if h.sample is not None:
                    h.sample = PosState(h.sample.module_id, float(pos), h.sample.short_state,
                                        h.sample.dio)
            except PowerCubeError as exc:
                self.log(f'{n}: position re-sync failed: {exc}')
            self.clutch[n] = ClutchState.ENGAGED
            self.clutch_reason[n] = ''
        if not_locked:
            return False, (f'pin of {", ".join(not_locked)} did not lock within '
                           f'{self.config.reengage_timeout_s:.1f} s: joint away from the lock '
                           'angle or pin stuck; clutch left compliant')
        return True, f'engaged: {", ".join(names)}'

    # -- shutdown --------------------------------------------------------------------------------
    def grasp_held(self) -> bool:
        """The magnet is on and may be holding a door (contact sensed, or no sensor to say)."""
        return self.magnet_on and self.grasp_attached() is not False

    def safe_outputs(self) -> str:
        """Put the Firmata outputs into their safe state for the driver's own shutdown.

        Safe is de-energised, the state the board falls into when it resets or loses power:
        every clutch solenoid off (the spring pins drop in and lock each joint once it is at
        its lock angle) and the magnet off. Except while the grasp holds a door: this driver
        cannot see whether the base moves, and dropping the door or locking an arm that the
        door is turning could do more harm than holding on, so magnet and solenoids are left
        as they are (the board holds them until it resets or loses power). Returns what it
        did, for the log.
        """
        if not self.io_ready():
            return f'{self._io_refusal()}: outputs left as the board has them'
        if self.grasp_held():
            return ('grasp held (magnet on): magnet and clutch solenoids left as they are; '
                    'the board keeps them until it resets or loses power')
        failed = []
        for name in self.clutch:
            if not self.io.digital_write(self.joints[name].solenoid_pin, False):
                failed.append(f'{name} solenoid')
            elif self.clutch[name] is not ClutchState.ENGAGED:
                self.clutch[name] = ClutchState.REENGAGING
                self.clutch_reason[name] = 'solenoid released at shutdown'
        with self._lock:
            self.magnet_on = False
        if not self.io.digital_write(self.config.magnet_pin, False):
            failed.append('magnet')
        if failed:
            return 'safe state incomplete, write failed: ' + ', '.join(failed)
        return 'safe state: clutch solenoids off (pins spring in), magnet off'

    # -- grasp -----------------------------------------------------------------------------------
    @property
    def has_grasp_sensor(self) -> bool:
        return self.config.grasp_sensor_pin is not None

    def grasp_attached(self) -> bool | None:
        """Contact sensor: True while the magnet holds the plate; None without a sensor.

        A disconnected bridge or a port not yet reported reads False (contact not confirmed)."""
        pin = self.config.grasp_sensor_pin
        if pin is None:
            return None
        if not self.io_ready():
            return False
        return bool(self.io.digital_read(pin))

    def track_grasp(self) -> bool | None:
        """Sample the sensor; count and log a loss of contact while the magnet is on."""
        attached = self.grasp_attached()
        with self._lock:
            before, self._grasp_seen = self._grasp_seen, attached
            lost = before is True and attached is False and self.magnet_on
            if lost:
                self.stats.grasp_losses += 1
        if lost:
            self.log('grasp lost while the magnet is on (breakaway): the contact sensor on '
                     f'D{self.config.grasp_sensor_pin} reads no contact')
        return attached

    def set_magnet(self, on: bool) -> tuple[bool, str]:
        """Magnet on/off; on succeeds only when the contact sensor confirms the plate is held."""
        if refusal := self._e_stop_refusal(f'switching the magnet {"on" if on else "off"}'):
            return False, refusal
        if refusal := self._io_refusal():
            return False, refusal
        pin = self.config.grasp_sensor_pin
        if on and pin is not None and self.io.digital_read(pin) is None:
            return False, (f'not switching the magnet on: the I/O bridge has not reported the '
                           f'grasp sensor (D{pin})')
        if not on:  # before the write: the contact that goes away now is no breakaway
            with self._lock:
                self.magnet_on = False
        if not self.io.digital_write(self.config.magnet_pin, on):
            return False, 'write to the I/O bridge failed'
        if not on:
            return True, 'magnet off'
        with self._lock:
            self.magnet_on = True
        if pin is None:
            return True, ('magnet on; attachment cannot be confirmed (no grasp sensor, '
                          'grasp_sensor_pin -1)')
        timeout = self.config.grasp_confirm_timeout_s
        start = self.clock()
        while not self.grasp_attached():
            if self.clock() - start >= timeout:
                self.stats.grasp_unconfirmed += 1
                return False, (f'magnet on, but the grasp sensor (D{pin}) reports no contact '
                               f'after {timeout:.2f} s (plate out of reach or magnet weak); '
                               'magnet left on')
            self.sleep(0.005)
        self.track_grasp()
        return True, f'magnet on, contact confirmed by D{pin} in {self.clock() - start:.3f} s'

    def grasp_report(self) -> tuple[str, str, dict[str, str]]:
        """(level, message, values) for the gripper's diagnostic status."""
        # sampled through the tracker, so a loss seen here is already in grasp_losses
        attached = self.track_grasp()
        pin = self.config.grasp_sensor_pin
        values = {'magnet_on': str(self.magnet_on),
                  'grasp_sensor_pin': str(pin) if pin is not None else 'none',
                  'attached': 'unknown' if attached is None else str(attached),
                  'grasp_losses': str(self.stats.grasp_losses),
                  'grasp_unconfirmed': str(self.stats.grasp_unconfirmed)}
        if attached is None:
            return 'ok', ('magnet on (no grasp sensor)' if self.magnet_on else 'magnet off'), \
                values
        if self.magnet_on and not attached:
            return 'warn', 'magnet on, no contact', values
        if attached:
            return 'ok', 'attached', values
        return 'ok', 'magnet off', values

    # -- reporting -----------------------------------------------------------------------------
    def module_report(self, name: str) -> tuple[str, str, dict[str, str]]:
        """(level, message, values) for a module's diagnostic status."""
        j, h = self.joints[name], self.health[name]
        values: dict[str, str] = {'joint': name, 'module_id': str(j.module_id)}
        if h.state is not None:
            values['state_word'] = f'0x{h.state.word:08X}'
            values['state_flags'] = '|'.join(h.state.names()) or 'none'
        if h.sample is not None:
            values['position_rad'] = f'{h.sample.position_rad:.5f}'
        if h.info is not None:
            values.update(version=f'0x{h.info.version:04X}', serial_no=str(h.info.serial_no),
                          gear_ratio=f'{h.info.gear_ratio:g}',
                          min_pos_rad=f'{h.info.min_pos_rad:g}',
                          max_pos_rad=f'{h.info.max_pos_rad:g}',
                          max_vel_radps=f'{h.info.max_vel_radps:g}',
                          max_acc_radps2=f'{h.info.max_acc_radps2:g}')
        if h.check is not None:
            values.update(h.check.values())
        values['consecutive_failures'] = str(h.consecutive_failures)
        values['last_error'] = h.last_error
        if j.clutched:
            values['clutch'] = self.clutch[name].value
            values['pin_locked'] = str(self.pin_locked(name))
            values['clutch_reason'] = self.clutch_reason[name]
        stats = self.bus.module_stats.get(j.module_id) if hasattr(self.bus, 'module_stats') \
            else None
        if stats is not None:
            values.update(stats.as_dict())
        if h.fault:
            return 'error', h.fault, values
        if not h.responding:
            return 'error', 'not responding', values
        if h.state is not None and h.state.halted:
            return 'warn', 'halted', values
        if h.state is not None and not h.state.homed:
            return 'warn', 'not homed', values
        return 'ok', 'ok', values
