"""One trial's mutable state, created fresh by `Sequencer.start`, and what the phase handlers
and the abort clean-up may do with the sequencer (`PhaseContext`).

Grouped by what it is about: whether the base bridge gave us the base, what we did to the arm
and gripper (and so must undo on an abort), the drive_away, the abort. The drive and abort
parts exist from the moment those begin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol

from door_opening_behavior.approach import ApproachPath, Pose2D
from door_opening_behavior.braking import Braking
from door_opening_behavior.breakaway import BreakawayDetector
from door_opening_behavior.drive_strategy import DriveStrategy
from door_opening_behavior.grasp_search import GraspSearch
from door_opening_behavior.trial_types import (
    Observation,
    Phase,
    Request,
    RobotInterface,
    SequencerConfig,
    TrialPlan,
)


@dataclass
class BaseHold:
    """The base bridge's answer to our commands: has it selected autonomy, and since when not."""

    asked_s: float | None = None          # the trial began commanding the base
    seen_autonomy: bool = False
    source_lost_s: float | None = None    # autonomy seen, then 'none' since this time


@dataclass
class ArmState:
    """What we did to the arm and gripper."""

    grasp_on: bool = False          # we asked for the magnet and have not released it
    release_asked: bool = False     # the magnet-off request went out (the base was stopped)
    clutch_opened: bool = False     # we retracted the pins and have not re-engaged them
    moving: bool = False            # a move is in flight (an abort halts it)
    targets: dict[str, float] | None = None   # the grasp angles commanded (None: the plan's)
    out: bool = False               # brought out to the grasp angles at the pre-grasp pose
    out_s: float = 0.0
    refusals_at_out: int = 0        # the arm driver's refused commands when it was sent out
    sent_s: float = 0.0             # the last move was sent
    rest_ref: dict[str, float | None] | None = None   # joints when they last moved
    rest_since_s: float = 0.0


@dataclass
class DriveState:
    origin: Pose2D                  # base_link in odom at the grasp
    start_s: float
    braking: Braking
    breakaway: BreakawayDetector
    speed_mps: float = 0.0          # commanded
    path_m: float = 0.0             # driven along the path (a corrected course curves)
    last_motion: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))
    end_s: float | None = None
    success_s: float | None = None  # drive time when the estimate passed the target
    grasp_held_at_success: bool = False


@dataclass
class BackoffState:
    """The reengage phase's drive further along the base's heading, after the release."""

    origin: Pose2D                  # base_link in odom where it began
    distance_m: float               # to drive (the config's, shortened to the plan's room)
    braking: Braking
    speed_mps: float = 0.0          # commanded
    done: bool = False              # it ended with the base at rest
    driven_m: float = 0.0           # by odometry, when it ended


class AbortStage(Enum):
    """The abort clean-up, in order (abort_cleanup.py has a handler for each)."""

    DRAIN = 'drain'               # a request still in flight must land before we undo it
    RELEASE = 'release'
    RELEASING = 'releasing'
    SETTLE = 'settle'             # the springs return the joints
    REENGAGE = 'reengage'
    REENGAGING = 'reengaging'
    FINISH = 'finish'
    FINISHED = 'finished'


@dataclass
class AbortState:
    reason: str
    aborted_in: Phase
    start_s: float
    stage: AbortStage = AbortStage.DRAIN
    halt: Request | None = None     # the arm halt in flight


@dataclass
class TrialState:
    plan: TrialPlan
    strategy: DriveStrategy
    start_s: float
    started_from: Phase = Phase.APPROACH   # the first phase: approach, or grasp (operator's)
    phase_start_s: float = 0.0
    stamp_s: float = 0.0            # phase-local timestamp (settling, retries)
    waiting_for: str = ''           # what the phase waits for (said when it times out)
    last_failure: str = ''          # the last refusal of a request the phase retries
    pending: Request | None = None
    resumed_s: float = -math.inf    # first tick after a stall of this process
    rebase_progress: bool = False   # re-base the progress model on odometry since then
    hold: BaseHold = field(default_factory=BaseHold)
    arm: ArmState = field(default_factory=ArmState)
    approach: ApproachPath | None = None
    search: GraspSearch | None = None     # the grasp's guarded search for the plate, if any
    drive: DriveState | None = None
    backoff: BackoffState | None = None
    abort: AbortState | None = None
    opening: float | None = None
    max_opening: float = 0.0
    notes: list[str] = field(default_factory=list)
    unresolved: list[str] = field(default_factory=list)
    finished_s: float | None = None
    stopped_since_s: float | None = None   # fresh odometry has shown the base still since
    recorder_noted: bool = False

    @property
    def backing_off(self) -> bool:
        """The back-off drives the base (it then holds the base as a drive does)."""
        return self.backoff is not None and not self.backoff.done

    def base_stopped(self, config: SequencerConfig, obs: Observation) -> bool:
        """The grasp rule's test: odometry no older than `odom_late_s` has shown the base
        below the stopped speeds for `stopped_dwell_s`. Never true without fresh odometry."""
        odom = obs.odom
        still = (obs.odom_fresh(config.odom_late_s)
                 and abs(odom.speed_mps) <= config.stopped_speed_mps
                 and abs(odom.turn_rate_radps) <= config.stopped_turn_rate_radps)
        if not still:
            self.stopped_since_s = None
            return False
        if self.stopped_since_s is None:
            self.stopped_since_s = obs.now_s
        return obs.now_s - self.stopped_since_s >= config.stopped_dwell_s

    def request(self, request: Request) -> None:
        self.pending = request

    def take_result(self) -> tuple[bool, str] | None:
        """The pending request's result once it is done (then forgotten), else None."""
        if self.pending is None or not self.pending.done():
            return None
        try:
            ok, msg = self.pending.result()
        except Exception as exc:  # a failed call is an answer too: "no"
            ok, msg = False, f'{type(exc).__name__}: {exc}'
        self.pending = None
        return bool(ok), str(msg)

    def take_retried_result(self, now_s: float) -> tuple[bool, str] | None:
        """`take_result` for a request retried while it is refused: an answer is stamped at
        `now_s` and a refusal kept in `last_failure` (cleared by an acceptance)."""
        res = self.take_result()
        if res is not None:
            self.stamp_s = now_s
            self.last_failure = '' if res[0] else res[1]
        return res

    def retry_due(self, now_s: float, retry_s: float) -> bool:
        """Nothing in flight, the last answer was a refusal, and `retry_s` has passed since."""
        return (self.pending is None and bool(self.last_failure)
                and now_s - self.stamp_s >= retry_s)


def why_not_stopped(config: SequencerConfig, obs: Observation) -> str:
    """What keeps the base from being confirmed stopped (for waits and the result)."""
    odom = obs.odom
    if odom is None:
        return 'no odometry received'
    age_s = obs.odom_age_s
    if age_s > config.odom_late_s:
        return f'no fresh odometry (last /odom {age_s:.2f} s ago)'
    return (f'odometry says {odom.speed_mps:.3f} m/s, {odom.turn_rate_radps:.3f} rad/s '
            '(or not still for long enough yet)')


class PhaseContext(Protocol):
    """The sequencer as the phase handlers and the abort clean-up see it."""

    config: SequencerConfig

    @property
    def robot(self) -> RobotInterface: ...

    @property
    def trial(self) -> TrialState: ...

    def stop_base(self) -> None: ...

    def enter_phase(self, phase: Phase, obs: Observation) -> None:
        """Check the phase's precondition (abort if it fails), then enter it."""

    def abort_trial(self, reason: str, obs: Observation) -> None:
        """Stop now; the clean-up runs on this and the following ticks."""

    def finish_trial(self, outcome: str, reason: str, obs: Observation) -> None:
        """Publish the result; the phase becomes DONE unless the trial is aborting."""
