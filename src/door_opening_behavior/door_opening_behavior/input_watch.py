"""The trial's fault model: the liveness and health of every input door_opener depends on.

ROS-free: the node reports what it heard (`heard(topic, now_s)`, `status(...)` for each
/diagnostics status, `source(...)` for /base/active_source), and `health(now_s)` turns the
last-seen times and the latest statuses into an `InputHealth`, which the sequencer reads on
every tick. An input is judged only once it has been heard: a robot without a recorder, say,
or a stand-in driver that publishes no diagnostics, is not a fault.

What counts as what (the names are the `InputHealth` fields):
- `base_link`: base_bridge's status ('base_bridge: rflex') at ERROR ('rFLEX port down',
  'no odometry reports from the rFLEX'), or not heard for `diagnostics_timeout_s`. A silent
  /odom is judged by the sequencer itself (it knows when the trial needs odometry).
- `arm_driver_gone`: no /joint_states for `joint_states_timeout_s`, no /arm/gripper/attached
  for `attached_timeout_s`, or no arm_driver status for `diagnostics_timeout_s`.
- `arm_fault`: an arm_driver status at ERROR, the first of: the CAN bus ('CAN interface
  lost'), a module ('arm module fault: <joint> module <id>: <why>'), the I/O bridge, the
  controller's latched fault.
- `recorder`: the trial_recorder's status at ERROR or not heard for `recorder_timeout_s`
  ('recorder stopped').
- `arm_refusals`, `arm_last_refusal`: how many commands the arm driver has refused and why the
  last one was (its controller status), so that a wait for the arm can name the refusal.
- `held_by`: teleop (or the rFLEX joystick) holds the base, from the moment it is the active
  source until `teleop_hold_s` after it stopped being it (the bridge keeps autonomy out that
  long after the last teleop command).

If this process stalls, everything it has heard looks old on the first call after the stall;
every input is then given its full timeout again from that call.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

ERROR = 2      # diagnostic_msgs/DiagnosticStatus.ERROR

ODOM, JOINT_STATES, ATTACHED = '/odom', '/joint_states', '/arm/gripper/attached'
BASE_STATUS = 'base_bridge: rflex'
RECORDER_STATUS = 'trial_recorder'
ARM_PREFIX = 'arm_driver: '
CAN_STATUS = 'arm_driver: CAN bus'
IO_STATUS = 'arm_driver: I/O bridge'
CONTROLLER_STATUS = 'arm_driver: controller'
MODULE_SUFFIX = ' module'
HOLDERS = ('teleop', 'joystick')   # active sources that hold autonomy out after they end
LINK_LOST = 'link_lost'            # the active source while base_bridge's rFLEX link is down


@dataclass(frozen=True)
class WatchConfig:
    joint_states_timeout_s: float = 0.5
    attached_timeout_s: float = 3.0        # the arm driver republishes it every second
    diagnostics_timeout_s: float = 3.0
    recorder_timeout_s: float = 3.0
    teleop_hold_s: float = 2.0             # as base_bridge's teleop_hold_s
    stall_gap_s: float = 0.25              # calls further apart than this: this process stalled

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {value}')


@dataclass(frozen=True)
class InputHealth:
    """What is wrong with the inputs now, each as the cause a trial would name (None: fine)."""

    base_link: str | None = None
    arm_driver_gone: str | None = None
    arm_fault: str | None = None
    recorder: str | None = None
    held_by: str | None = None          # 'teleop' / 'joystick' while its hold lasts
    hold_left_s: float = 0.0
    arm_refusals: int = 0               # commands the arm driver refused (its controller)
    arm_last_refusal: str = ''

    @property
    def trial_fault(self) -> str | None:
        """The first of the faults that end a trial: base link, arm driver, arm hardware."""
        return self.base_link or self.arm_driver_gone or self.arm_fault


HEALTHY = InputHealth()


@dataclass(frozen=True)
class StatusReport:
    level: int
    message: str
    values: Mapping[str, str] = field(default_factory=dict)
    received_s: float = 0.0


class InputWatch:
    """Last-seen times and latest statuses of the trial's inputs; see the module docstring."""

    def __init__(self, config: WatchConfig | None = None) -> None:
        self.config = config or WatchConfig()
        self._seen: dict[str, float] = {}
        self._status: dict[str, StatusReport] = {}
        self._source: str | None = None
        self._hold_until_s = -math.inf
        self._last_call_s: float | None = None
        self._resumed_s = -math.inf

    # -- what the node heard -------------------------------------------------------------------
    def heard(self, topic: str, now_s: float) -> None:
        self._seen[topic] = now_s

    def status(self, name: str, level: int, message: str, values: Mapping[str, str],
               now_s: float) -> None:
        """One /diagnostics status; only those the watch judges are kept."""
        if name in (BASE_STATUS, RECORDER_STATUS) or name.startswith(ARM_PREFIX):
            self._status[name] = StatusReport(int(level), message, dict(values), now_s)
            self._seen[name] = now_s

    def source(self, source: str, now_s: float) -> None:
        if source in HOLDERS:
            self._hold_until_s = math.inf
        elif self._source in HOLDERS:
            self._hold_until_s = now_s + self.config.teleop_hold_s
        self._source = source

    # -- what it means -------------------------------------------------------------------------
    def health(self, now_s: float) -> InputHealth:
        if self._last_call_s is not None and now_s - self._last_call_s > self.config.stall_gap_s:
            self._resumed_s = now_s
        self._last_call_s = now_s
        held_by, hold_left = None, 0.0
        if now_s < self._hold_until_s:
            held_by = self._source if self._source in HOLDERS else HOLDERS[0]
            hold_left = self._hold_until_s - now_s
        ctl = self._status.get(CONTROLLER_STATUS)
        values = {} if ctl is None else ctl.values
        try:
            refusals = int(values.get('commands_refused', 0))
        except ValueError:
            refusals = 0
        return InputHealth(base_link=self._base_link(now_s),
                           arm_driver_gone=self._arm_gone(now_s),
                           arm_fault=self._arm_fault(), recorder=self._recorder(now_s),
                           held_by=held_by, hold_left_s=hold_left, arm_refusals=refusals,
                           arm_last_refusal=str(values.get('last_refusal', '')))

    def _silent_s(self, key: str, now_s: float, timeout_s: float) -> float | None:
        """How long `key` has not been heard, if longer than `timeout_s` (and it ever was)."""
        seen = self._seen.get(key)
        if seen is None or now_s - max(seen, self._resumed_s) <= timeout_s:
            return None
        return now_s - seen

    def _base_link(self, now_s: float) -> str | None:
        if self._source == LINK_LOST:
            return 'lost base link: base_bridge reports the rFLEX link lost'
        silent = self._silent_s(BASE_STATUS, now_s, self.config.diagnostics_timeout_s)
        if silent is not None:
            return f'lost base link: base_bridge silent (no /diagnostics for {silent:.1f} s)'
        report = self._status.get(BASE_STATUS)
        if report is not None and report.level >= ERROR:
            return f'lost base link: {BASE_STATUS}: {report.message}'
        return None

    def _arm_gone(self, now_s: float) -> str | None:
        cfg = self.config
        for key, timeout_s in ((JOINT_STATES, cfg.joint_states_timeout_s),
                               (ATTACHED, cfg.attached_timeout_s),
                               (CONTROLLER_STATUS, cfg.diagnostics_timeout_s)):
            silent = self._silent_s(key, now_s, timeout_s)
            if silent is not None:
                what = f'{key}' if key.startswith('/') else '/diagnostics'
                return f'arm driver gone (no {what} for {silent:.2f} s)'
        return None

    def _arm_fault(self) -> str | None:
        reports = self._status
        can = reports.get(CAN_STATUS)
        if can is not None and can.level >= ERROR:
            return f'CAN interface lost ({CAN_STATUS}: {can.message})'
        for name in sorted(reports):
            report = reports[name]
            if name.endswith(MODULE_SUFFIX) and report.level >= ERROR:
                joint = name[len(ARM_PREFIX):-len(MODULE_SUFFIX)]
                module = report.values.get('module_id', '?')
                return f'arm module fault: {joint} module {module}: {report.message}'
        io = reports.get(IO_STATUS)
        if io is not None and io.level >= ERROR:
            return f'arm I/O bridge lost ({IO_STATUS}: {io.message})'
        ctl = reports.get(CONTROLLER_STATUS)
        if ctl is not None and ctl.level >= ERROR:
            return f'arm driver fault ({ctl.message})'
        return None

    def _recorder(self, now_s: float) -> str | None:
        silent = self._silent_s(RECORDER_STATUS, now_s, self.config.recorder_timeout_s)
        if silent is not None:
            return f'recorder stopped (trial_recorder silent for {silent:.1f} s)'
        report = self._status.get(RECORDER_STATUS)
        if report is not None and report.level >= ERROR:
            return f'recorder stopped ({RECORDER_STATUS}: {report.message})'
        return None
