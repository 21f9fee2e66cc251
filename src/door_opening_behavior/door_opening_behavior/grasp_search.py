"""The guarded contact search for the handle plate (ROS-free).

The approach stops where odometry says the grasp pose is, and the arm aims the magnet from
there; a skid-steer's odometry is centimetres off after a few metres, so the magnet can end in
front of the plate or beside it. With the magnet on and the grasp sensor still reading no
contact, the grasp phase moves the magnet (clutches engaged) through this bounded pattern of
offsets from the estimated plate face, each reached by the re-aim's inverse kinematics
(`TrialPlan.arm_targets_at`), and stops the moment the sensor confirms contact:

1. from where the re-aim left the magnet (`standoff_m` in front of the plate, or on it), slowly
   along the plate's normal into the door, to `along_m`;
2. for each column across the plate, nearest first and alternating sides (every `step_m` out
   to `across_m`): back off to `along_m` in front of the plate (so the face never drags across
   the plate), move across there, then slowly in along the normal to `along_m` into the door.

Offsets are (across, into): across along the door's +X, into the door along its -Y normal, in
metres from the estimated plate face centre.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from door_opening_behavior.approach import Pose2D

_MIN_MOVE_S = 0.02     # the shortest ramp sent to the arm
MAX_STEP_M = 0.002     # the sweeps' moves are no longer than this (a late stop's overshoot)
MAX_REPOSITION_STEP_M = 0.01   # nor those backing off and across, clear of the plate
HISTORY_S = 0.5        # how far back the search keeps the joints


@dataclass(frozen=True)
class SearchConfig:
    """Bounds and speeds of the search; `along_m` 0 switches it off (no contact: grasp failed)."""

    along_m: float = 0.02          # swept to this far into the door (and backed off this far out)
    across_m: float = 0.02         # columns out to this far either side
    step_m: float = 0.02           # between columns
    standoff_m: float = 0.0        # the re-aim holds the magnet this far in front of the plate
    speed_mps: float = 0.015       # the magnet along the normal, where it can meet the plate
    reposition_speed_mps: float = 0.06   # backing off and across, clear of the plate
    # From the magnet sticking to the sensor's word reaching the sequencer: on contact the arm
    # goes back to where it was this long before, where the grasp's weld formed (the rigid arm
    # pressing on past it would peel the magnet off).
    contact_latency_s: float = 0.03

    def __post_init__(self) -> None:
        for name in ('along_m', 'across_m', 'standoff_m'):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 0.2):
                raise ValueError(f'SearchConfig.{name} must be in [0, 0.2] m, got {value}')
        if not (math.isfinite(self.contact_latency_s) and 0.0 <= self.contact_latency_s
                <= HISTORY_S):
            raise ValueError(f'SearchConfig.contact_latency_s must be in [0, {HISTORY_S}] s, '
                             f'got {self.contact_latency_s}')
        for name in ('step_m', 'speed_mps', 'reposition_speed_mps'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'SearchConfig.{name} must be finite and > 0, got {value}')
        if self.standoff_m > self.along_m:
            raise ValueError(f'SearchConfig.standoff_m ({self.standoff_m}) must not exceed '
                             f'along_m ({self.along_m}): the sweeps start from along_m out')

    @property
    def enabled(self) -> bool:
        return self.along_m > 0.0

    @property
    def start_m(self) -> tuple[float, float]:
        """Where the re-aim leaves the magnet: the pattern's start (across, into)."""
        return 0.0, -self.standoff_m

    def describe(self) -> str:
        return (f'searched ±{self.along_m * 1000:.0f} mm along / '
                f'±{self.across_m * 1000:.0f} mm across')


@dataclass(frozen=True)
class SearchMove:
    """One move of the magnet to (across_m, into_m), at speed_mps; `guarded`: part of a sweep
    along the normal, where it meets the plate."""

    across_m: float
    into_m: float
    speed_mps: float
    guarded: bool

    def duration_s(self, start: tuple[float, float]) -> float:
        distance = math.hypot(self.across_m - start[0], self.into_m - start[1])
        return max(_MIN_MOVE_S, distance / self.speed_mps)


def columns_m(cfg: SearchConfig) -> list[float]:
    """Offsets across of the side columns: nearest first, + before -, none beyond across_m."""
    out: list[float] = []
    k = 1
    while k * cfg.step_m <= cfg.across_m + 1e-9:
        out += [k * cfg.step_m, -k * cfg.step_m]
        k += 1
    return out


def search_segments(cfg: SearchConfig) -> tuple[SearchMove, ...]:
    """The pattern's straight segments, in order, starting from where the re-aim left the
    magnet (`start_m`)."""
    if not cfg.enabled:
        return ()
    slow, fast, a = cfg.speed_mps, cfg.reposition_speed_mps, cfg.along_m
    moves = [SearchMove(0.0, a, slow, True)]
    here = 0.0
    for across in columns_m(cfg):
        moves += [SearchMove(here, -a, fast, False), SearchMove(across, -a, fast, False),
                  SearchMove(across, a, slow, True)]
        here = across
    return tuple(moves)


def search_pattern(cfg: SearchConfig) -> tuple[SearchMove, ...]:
    """The segments cut into moves of at most `MAX_STEP_M` (`MAX_REPOSITION_STEP_M` clear of
    the plate), each aimed by the kinematics and
    reached before the next: near the arm's reach a straight line in the door is far from
    straight in joint space."""
    out: list[SearchMove] = []
    here = cfg.start_m
    for seg in search_segments(cfg):
        length = math.hypot(seg.across_m - here[0], seg.into_m - here[1])
        step = MAX_STEP_M if seg.guarded else MAX_REPOSITION_STEP_M
        n = max(1, math.ceil(length / step - 1e-9))
        for k in range(1, n + 1):
            f = k / n
            out.append(SearchMove(here[0] + f * (seg.across_m - here[0]),
                                  here[1] + f * (seg.into_m - here[1]), seg.speed_mps,
                                  seg.guarded))
        here = (seg.across_m, seg.into_m)
    return tuple(out)


def pattern_duration_s(cfg: SearchConfig, per_move_s: float = 0.0) -> float:
    """The whole pattern's ramp time, plus `per_move_s` for each move (reaching, settling)."""
    here, total = cfg.start_m, 0.0
    for move in search_pattern(cfg):
        total += move.duration_s(here) + per_move_s
        here = (move.across_m, move.into_m)
    return total


@dataclass
class GraspSearch:
    """Where one search is: the move in flight and when it was sent (the phase owns the arm)."""

    config: SearchConfig
    start_s: float
    base_pose: Pose2D                      # base_link in odom: every point is aimed from it
    moves: tuple[SearchMove, ...] = ()
    index: int = -1                        # the move in flight (-1: none sent yet)
    sent_s: float = 0.0
    duration_s: float = 0.0
    origin: tuple[float, float] | None = None   # where the move in flight began
    from_joints: dict[str, float] = field(default_factory=dict)   # the move in flight's start
    to_joints: dict[str, float] = field(default_factory=dict)     # and its targets
    history: list[tuple[float, dict[str, float]]] = field(default_factory=list)  # (t, joints)
    found_s: float | None = None           # the sensor confirmed contact
    found_at_m: tuple[float, float] = (0.0, 0.0)   # where the magnet was then (across, into)

    def __post_init__(self) -> None:
        if not self.moves:
            self.moves = search_pattern(self.config)
        if self.origin is None:
            self.origin = self.config.start_m

    @property
    def move(self) -> SearchMove | None:
        return self.moves[self.index] if 0 <= self.index < len(self.moves) else None

    def next_move(self, now_s: float) -> SearchMove | None:
        """Advance to the next move (sent at `now_s`); None once the pattern is exhausted."""
        if self.move is not None:
            self.origin = (self.move.across_m, self.move.into_m)
        self.index += 1
        move = self.move
        if move is None:
            return None
        self.sent_s = now_s
        self.duration_s = move.duration_s(self.origin)
        return move

    def aimed(self, from_joints: Mapping[str, float], to_joints: Mapping[str, float]) -> None:
        """The move in flight goes from these joint angles to those."""
        self.from_joints, self.to_joints = dict(from_joints), dict(to_joints)

    def offset_at(self, joints: Mapping[str, float]) -> tuple[float, float]:
        """Where the magnet is along the move in flight, by how far the joints have come from
        its start towards its targets (a short move is near straight in joint space)."""
        move = self.move
        if move is None:
            return self.origin
        span = {n: t - self.from_joints[n] for n, t in self.to_joints.items()
                if n in self.from_joints and math.isfinite(joints.get(n, math.nan))}
        norm = sum(d * d for d in span.values())
        f = 1.0 if norm <= 0.0 else sum(
            (joints[n] - self.from_joints[n]) * d for n, d in span.items()) / norm
        f = min(1.0, max(0.0, f))
        return (self.origin[0] + f * (move.across_m - self.origin[0]),
                self.origin[1] + f * (move.into_m - self.origin[1]))

    def record(self, now_s: float, joints: Mapping[str, float]) -> None:
        """Keep the joints of the last `HISTORY_S` (where the arm was when the magnet stuck)."""
        self.history.append((now_s, dict(joints)))
        while self.history and self.history[0][0] < now_s - HISTORY_S:
            self.history.pop(0)

    def joints_at(self, t_s: float) -> dict[str, float] | None:
        """The joints last recorded at or before `t_s` (the oldest kept if none; None: none)."""
        if not self.history:
            return None
        older = [j for t, j in self.history if t <= t_s]
        return dict(older[-1] if older else self.history[0][1])

    def exhausted_reason(self) -> str:
        return f'handle plate not found: {self.config.describe()}'
