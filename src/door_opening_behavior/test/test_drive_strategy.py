"""The drive_away's DriveStrategy seam: the two built-in strategies with plain numbers, the
registry, and a third, test-only strategy plugged in by registering it, driving a whole trial on
the fake robot without any change to the sequencer."""

import dataclasses
import math

import pytest
from door_opener_fakes import TARGETS, FakeRobot, run

from door_opening_behavior.approach import Pose2D
from door_opening_behavior.drive_strategy import (
    DRIVE_STRATEGIES,
    CourseCorrection,
    DriveStrategy,
    StraightLine,
    drive_strategy_for,
    extrapolated,
    register_drive_strategy,
)
from door_opening_behavior.sequencer import (
    CourseStep,
    DoorEstimate,
    Phase,
    Sequencer,
    SequencerConfig,
    TrialPlan,
)

RAD_PER_M = 2.0          # fake door: opening = 2 rad per metre of travel
AHEAD = Pose2D(0.3, 0.0, 0.0)


def fake_plan(*, end_m: float = 1.0, target: float = 1.2, course=None) -> TrialPlan:
    return TrialPlan(object_name='fake', opening_unit='rad', theta3_0_rad=0.3, gamma_rad=0.7,
                     grasp_pose=Pose2D(0.5, 0.2, 0.3), arm_targets=TARGETS,
                     success_target=target,
                     estimate=lambda m: DoorEstimate(opening=RAD_PER_M * m.x_m),
                     travel_ok=lambda s: s <= end_m, limit_reason='fake limit', course=course)


# -- the built-in strategies ---------------------------------------------------------------------
def test_straight_line_brakes_once_the_margin_reaches_the_workspace_end():
    s = StraightLine(fake_plan(end_m=1.0), SequencerConfig())
    assert s.limit_reason(AHEAD, 0.3, margin_m=0.69) is None
    why = s.limit_reason(AHEAD, 0.3, margin_m=0.71)
    assert why == ('kinematic limit (fake limit): braking 0.300 m into the drive to stay '
                   'inside the arm workspace')
    assert s.turn_rate_radps(1.0) == 0.0


def test_straight_line_plans_its_room_from_the_end_the_real_grasp_gives():
    plan = dataclasses.replace(fake_plan(end_m=1.0), straight_end_m=1.0,
                               straight_end_at=lambda grasp: 0.9 + grasp.x_m)
    s = StraightLine(plan, SequencerConfig())
    assert s.room_m(AHEAD, 0.3) == pytest.approx(0.7)       # before the drive: the plan's end
    s.start(Pose2D(-0.05, 0.0, 0.0))
    assert s.room_m(AHEAD, 0.3) == pytest.approx(0.55)
    assert s.limit_reason(AHEAD, 0.3, margin_m=0.5) is None
    why = s.limit_reason(AHEAD, 0.3, margin_m=0.6)
    assert why.startswith('kinematic limit (fake limit), 0.850 m from the grasp the base took')
    assert StraightLine(fake_plan(), SequencerConfig()).room_m(AHEAD, 0.3) is None
    step = CourseStep(curvature_per_m=0.0, room_m=0.4, limit='fake stop')
    assert CourseCorrection(dataclasses.replace(plan, course=lambda m, p: step),
                            SequencerConfig()).room_m(AHEAD, 0.3) is None


def test_top_speed_is_the_lower_of_the_config_and_the_plan():
    cfg = SequencerConfig(drive_speed_mps=0.8)
    assert StraightLine(fake_plan(), cfg).top_speed_mps() == 0.8
    slower = dataclasses.replace(fake_plan(), drive_speed_mps=0.5)
    assert StraightLine(slower, cfg).top_speed_mps() == 0.5


def test_course_correction_turns_within_its_limit_and_brakes_on_the_course_room():
    step = CourseStep(curvature_per_m=3.0, room_m=0.4, limit='fake stop')
    plan = fake_plan(course=lambda motion, path_m: step)
    s = CourseCorrection(plan, SequencerConfig(course_max_turn_rate_radps=1.0))
    s.update(AHEAD, 0.3, DoorEstimate(0.6))
    assert s.turn_rate_radps(0.2) == pytest.approx(0.6)
    assert s.turn_rate_radps(0.5) == 1.0                      # clamped
    assert s.turn_rate_radps(0.0) == 0.0
    assert s.limit_reason(AHEAD, 0.3, margin_m=0.3) is None
    assert 'kinematic limit (fake stop)' in s.limit_reason(AHEAD, 0.3, margin_m=0.5)
    s.update(AHEAD, 0.3, None)                                # no solution: straight rules
    assert s.turn_rate_radps(0.5) == 0.0
    assert 'fake limit' in s.limit_reason(AHEAD, 0.3, margin_m=0.71)


def test_course_correction_plans_its_speed_from_the_room_and_the_load_limit():
    """The room the chosen heading leaves is the drive's room (its speed is planned from it, as
    the straight drive's from its end), and the load model's speed caps the top speed."""
    step = CourseStep(curvature_per_m=0.0, room_m=0.25, limit='fake stop', speed_limit_mps=0.4)
    plan = fake_plan(course=lambda motion, path_m: step)
    s = CourseCorrection(plan, SequencerConfig(drive_speed_mps=1.0))
    assert s.room_m(AHEAD, 0.3) is None and s.top_speed_mps() == 1.0    # nothing asked yet
    s.update(AHEAD, 0.3, DoorEstimate(0.6))
    assert s.room_m(AHEAD, 0.3) == 0.25
    assert s.top_speed_mps() == 0.4
    # odometry late: the base may be 0.1 m on by now, and that much of the room is gone
    assert s.room_m(Pose2D(0.4, 0.0, 0.0), 0.3) == pytest.approx(0.15)
    assert 'fake stop' in s.limit_reason(Pose2D(0.5, 0.0, 0.0), 0.3, margin_m=0.1)
    s.update(AHEAD, 0.3, None)
    assert s.room_m(AHEAD, 0.3) is None and s.top_speed_mps() == 1.0


def test_course_correction_steers_from_the_odometry_extrapolated_over_its_age():
    """The course is asked where the base is by now: the last odometry carried on by the
    commanded speed and turn rate over its age; its room counts from there."""
    asked = []
    step = CourseStep(curvature_per_m=2.0, room_m=0.3, limit='fake stop')
    plan = fake_plan(course=lambda motion, path_m: asked.append((motion, path_m)) or step)
    s = CourseCorrection(plan, SequencerConfig(course_max_turn_rate_radps=1.0))
    s.update(AHEAD, 0.3, DoorEstimate(0.6), odom_age_s=0.1)
    assert asked[-1] == (AHEAD, 0.3)                   # nothing commanded yet: nothing to add
    assert s.turn_rate_radps(0.4) == pytest.approx(0.8)
    s.update(AHEAD, 0.3, DoorEstimate(0.6), odom_age_s=0.1)
    motion, path_m = asked[-1]
    assert path_m == pytest.approx(0.34)
    assert motion.yaw_rad == pytest.approx(0.08)
    # 0.04 m on the arc of radius 0.5 m: its chord, 2 x 0.5 sin(0.04), at half the turn
    chord = math.sin(0.04)
    assert (motion.x_m, motion.y_m) == pytest.approx(
        (0.3 + chord * math.cos(0.04), chord * math.sin(0.04)), abs=1e-12)
    assert s.room_m(motion, 0.34) == pytest.approx(0.3)
    assert s.room_m(AHEAD, 0.3) == pytest.approx(0.3)
    # the sequencer's own extrapolation, straight on, is no further ahead than the step's
    assert s.room_m(Pose2D(0.34, 0.0, 0.0), 0.34) == pytest.approx(0.3, abs=1e-4)
    assert s.room_m(Pose2D(0.4, 0.0, 0.0), 0.4) == pytest.approx(0.3 - (0.1 - chord))


def test_course_correction_ramps_its_turn_rate_no_faster_than_the_load_allows():
    """With dt given the turn rate moves toward the chosen one by at most the step's turn
    acceleration times dt, from the rate it last commanded; without dt it is not ramped."""
    step = CourseStep(curvature_per_m=4.0, room_m=1.0, limit='fake stop',
                      turn_accel_limit_radps2=0.5)
    plan = fake_plan(course=lambda motion, path_m: step)
    s = CourseCorrection(plan, SequencerConfig(course_max_turn_rate_radps=1.0))
    s.update(AHEAD, 0.3, DoorEstimate(0.6))
    rates = [s.turn_rate_radps(0.25, 0.02) for _ in range(5)]
    assert rates == pytest.approx([0.01, 0.02, 0.03, 0.04, 0.05])
    flipped = dataclasses.replace(step, curvature_per_m=-4.0)
    s.plan = dataclasses.replace(plan, course=lambda motion, path_m: flipped)
    s.update(AHEAD, 0.3, DoorEstimate(0.6))
    assert s.turn_rate_radps(0.25, 0.02) == pytest.approx(0.04)          # back down, not a flip
    assert s.turn_rate_radps(0.25) == pytest.approx(-1.0)                # not ramped


def test_course_correction_slows_where_its_curvature_would_turn_too_fast():
    step = CourseStep(curvature_per_m=-3.0, room_m=1.0, limit='fake stop')
    plan = fake_plan(course=lambda motion, path_m: step)
    s = CourseCorrection(plan, SequencerConfig(drive_speed_mps=0.5,
                                               course_max_turn_rate_radps=1.0))
    s.update(AHEAD, 0.3, DoorEstimate(0.6))
    assert s.top_speed_mps() == pytest.approx(1.0 / 3.0)
    assert s.turn_rate_radps(s.top_speed_mps()) == pytest.approx(-1.0)


def test_extrapolated_motion_follows_the_arc():
    start = Pose2D(1.0, 2.0, math.pi / 2)
    assert extrapolated(start, 0.5, 0.0, 0.2) == Pose2D(1.0, 2.1, math.pi / 2)
    assert extrapolated(start, 0.5, 1.0, 0.0) == start
    # a quarter circle of radius 0.5 turning left: ends 0.5 left and 0.5 ahead
    end = extrapolated(start, 0.5, 1.0, math.pi / 2)
    assert (end.x_m, end.y_m, end.yaw_rad) == pytest.approx((0.5, 2.5, math.pi))


def test_course_correction_refuses_a_plan_without_a_course_model():
    assert 'no course model' in CourseCorrection.refuses(fake_plan())
    assert StraightLine.refuses(fake_plan()) is None


def test_the_config_picks_the_strategy():
    assert drive_strategy_for(SequencerConfig()) is StraightLine
    assert drive_strategy_for(SequencerConfig(course_correction=True)) is CourseCorrection
    assert drive_strategy_for(SequencerConfig(drive_strategy='course_correction')) \
        is CourseCorrection
    with pytest.raises(ValueError, match='unknown drive strategy'):
        Sequencer(SequencerConfig(drive_strategy='strait'))
    with pytest.raises(ValueError, match='course_correction is on'):
        SequencerConfig(course_correction=True, drive_strategy='straight')
    with pytest.raises(ValueError, match='already registered'):
        register_drive_strategy('straight', CourseCorrection)


# -- a third strategy, plugged in ------------------------------------------------------------------
class ConstantSlow(DriveStrategy):
    """Creeps straight ahead at a constant slow speed; brakes at the straight workspace end."""

    SPEED_MPS = 0.2

    def __init__(self, plan: TrialPlan, config: SequencerConfig) -> None:
        super().__init__(plan, config)
        self.updates = 0

    def top_speed_mps(self) -> float:
        return self.SPEED_MPS

    def update(self, motion, path_m, estimate, odom_age_s=0.0) -> None:
        self.updates += 1

    def limit_reason(self, motion, path_m, margin_m):
        return None if self.plan.travel_ok(motion.x_m + margin_m) else 'slow: workspace ends'

    def turn_rate_radps(self, speed_mps: float, dt_s: float = 0.0) -> float:
        return 0.0


class Refusing(ConstantSlow):
    @classmethod
    def refuses(cls, plan):
        return f'{plan.object_name} is not for this strategy'


@pytest.fixture
def registered(monkeypatch):
    monkeypatch.setitem(DRIVE_STRATEGIES, 'constant_slow', ConstantSlow)
    monkeypatch.setitem(DRIVE_STRATEGIES, 'refusing', Refusing)


def _trial(plan, **cfg):
    robot = FakeRobot()
    seq = Sequencer(SequencerConfig(**cfg))
    seq.setup(robot)
    ok, msg = seq.start(plan, robot.observe())
    assert ok, msg
    drive_cmds = []
    outputs, result = run(seq, robot, each_tick=lambda r, out: drive_cmds.append(r.cmd)
                          if out.phase is Phase.DRIVE_AWAY else None)
    return seq, robot, outputs, result, drive_cmds


def test_a_registered_strategy_drives_the_whole_trial(registered):
    seq, robot, outputs, result, drive_cmds = _trial(fake_plan(),
                                                     drive_strategy='constant_slow')
    phases = [o.phase for i, (_, o) in enumerate(outputs)
              if i == 0 or outputs[i - 1][1].phase is not o.phase]
    assert phases == [Phase.APPROACH, Phase.POSITION_ARM, Phase.GRASP, Phase.DISENGAGE,
                      Phase.DRIVE_AWAY, Phase.RELEASE, Phase.REENGAGE, Phase.DONE]
    assert result.outcome == 'success', result
    assert isinstance(seq.trial.strategy, ConstantSlow) and seq.trial.strategy.updates > 50
    speeds = [v for v, _ in drive_cmds]
    assert max(speeds) == pytest.approx(ConstantSlow.SPEED_MPS)
    assert all(w == 0.0 for _, w in drive_cmds)
    # 0.6 m at 0.2 m/s (after 0.2 s of ramp): about 3.1 s, where the straight drive takes ~1.1
    assert 3.0 < result.time_to_success_s < 3.4
    assert robot.cmd == (0.0, 0.0) and robot.clutch_engaged and not robot.magnet


def test_a_registered_strategy_brakes_on_its_own_limit(registered):
    # no back-off after the release: where the base ends is where the drive stopped
    seq, robot, _, result, _ = _trial(fake_plan(end_m=0.4), drive_strategy='constant_slow',
                                      backoff_m=0.0)
    assert result.outcome == 'failure' and result.reason.startswith('slow: workspace ends')
    assert robot.pose.relative_to(seq.trial.drive.origin).x_m <= 0.4


def test_a_strategy_that_refuses_the_plan_stops_the_start(registered):
    robot = FakeRobot()
    seq = Sequencer(SequencerConfig(drive_strategy='refusing'))
    seq.setup(robot)
    ok, msg = seq.start(fake_plan(), robot.observe())
    assert not ok and msg == 'fake is not for this strategy'
    assert seq.phase is Phase.IDLE and robot.cmd_log == []


def test_each_trial_gets_its_own_strategy_instance(registered):
    robot = FakeRobot()
    seq = Sequencer(SequencerConfig(drive_strategy='constant_slow'))
    seq.setup(robot)
    strategies = []
    for _ in range(2):
        assert seq.start(fake_plan(), robot.observe())[0]
        strategies.append(seq.trial.strategy)
        seq.request_abort('abort requested', robot.observe())
        run(seq, robot)
    assert strategies[0] is not strategies[1]
    assert all(isinstance(s, ConstantSlow) for s in strategies)


class LateOdometry(FakeRobot):
    """Odometry that stops coming for `gap_s` once the base is within `from_end_m` of 1 m
    from the fake plan's grasp pose."""

    gap_s = 0.7
    from_end_m = 0.03

    def observe(self):
        obs = super().observe()
        if not hasattr(self, '_late'):
            self._late = None
        ahead = self.pose.relative_to(fake_plan().grasp_pose).x_m
        if self._late is None and ahead > 1.0 - self.from_end_m:
            self._late = (self.now_s, obs.odom)
        if self._late is not None and self.now_s - self._late[0] < self.gap_s:
            obs = dataclasses.replace(obs, odom=self._late[1])
        return obs


@pytest.mark.parametrize('robot_cls', [FakeRobot, LateOdometry])
def test_the_straight_drive_stops_its_margin_short_of_the_end_even_on_late_odometry(robot_cls):
    plan = dataclasses.replace(fake_plan(end_m=1.0, target=5.0), straight_end_m=1.0)
    robot = robot_cls(base_lag_s=0.05)
    cfg = SequencerConfig(drive_speed_mps=0.5, drive_accel_mps2=0.5, odom_timeout_s=1.0,
                          drive_away_timeout_s=30.0)
    seq = Sequencer(cfg)
    seq.setup(robot)
    assert seq.start(plan, robot.observe())[0]
    run(seq, robot, until=lambda out: out.phase is Phase.RELEASE)
    travel = robot.pose.relative_to(seq.trial.drive.origin).x_m   # where the drive stopped
    _outputs, result = run(seq, robot)
    assert result.outcome == 'failure' and result.reason.startswith('kinematic limit')
    assert 1.0 - cfg.workspace_margin_m - 0.004 < travel < 1.0


def test_a_drive_to_the_real_grasps_limit_goes_on_where_the_planned_chain_has_no_solution():
    """The estimate runs on the planned grasp's chain, which ends at 0.9 m; the grasp the base
    took reaches 1.0 m: the drive goes on to that limit rather than stopping at 0.9."""
    plan = dataclasses.replace(
        fake_plan(end_m=0.9, target=5.0), straight_end_m=0.9,
        straight_end_at=lambda grasp: 1.0,
        estimate=lambda m: None if m.x_m > 0.9 else DoorEstimate(opening=RAD_PER_M * m.x_m))
    robot = FakeRobot(base_lag_s=0.05)
    cfg = SequencerConfig(drive_speed_mps=0.5, drive_accel_mps2=0.5, drive_away_timeout_s=30.0)
    seq = Sequencer(cfg)
    seq.setup(robot)
    assert seq.start(plan, robot.observe())[0]
    run(seq, robot, until=lambda out: out.phase is Phase.RELEASE)
    travel = robot.pose.relative_to(seq.trial.drive.origin).x_m   # where the drive stopped
    _outputs, result = run(seq, robot)
    assert result.reason.startswith('kinematic limit (fake limit), 1.000 m from the grasp')
    assert 1.0 - cfg.workspace_margin_m - 0.004 < travel < 1.0
