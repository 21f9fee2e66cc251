"""The guarded contact search: its pattern, and the grasp phase running it on the fake robot.

The fake plan aims the arm linearly: base_yaw_joint moves 2 rad per metre across the plate,
wrist_yaw_joint 2 rad per metre into the door, so the test can tell from the joints where the
magnet is and whether its face meets a plate placed somewhere the estimate did not put it
(within the simulator's contact rule: centre within 17.5 mm across, from 5 mm in front of the
plate to 15 mm pressed onto it).
"""

import dataclasses
import math

import pytest
from door_opener_fakes import TARGETS, FakeRobot, run

from door_opening_behavior.approach import Pose2D
from door_opening_behavior.grasp_search import (
    MAX_REPOSITION_STEP_M,
    MAX_STEP_M,
    SearchConfig,
    columns_m,
    pattern_duration_s,
    search_pattern,
    search_segments,
)
from door_opening_behavior.sequencer import (
    DoorEstimate,
    Phase,
    Sequencer,
    SequencerConfig,
    TrialPlan,
)

RAD_PER_M = 2.0


def aim(base: Pose2D, offset=(0.0, 0.0)):
    return {'base_yaw_joint': TARGETS['base_yaw_joint'] + RAD_PER_M * offset[0],
            'wrist_yaw_joint': TARGETS['wrist_yaw_joint'] + RAD_PER_M * offset[1]}


def magnet_at(joints) -> tuple[float, float]:
    return ((joints['base_yaw_joint'] - TARGETS['base_yaw_joint']) / RAD_PER_M,
            (joints['wrist_yaw_joint'] - TARGETS['wrist_yaw_joint']) / RAD_PER_M)


def make_plan(*, reaim=True, ends=None) -> TrialPlan:
    def estimate(motion: Pose2D):
        return DoorEstimate(opening=2.0 * motion.x_m)

    def straight_end_at(base: Pose2D, plate_offset_m=(0.0, 0.0)) -> float:
        ends.append(plate_offset_m)
        return 1.0
    return TrialPlan(object_name='fake', opening_unit='rad', theta3_0_rad=0.3, gamma_rad=0.7,
                     grasp_pose=Pose2D(0.5, 0.2, 0.3), arm_targets=TARGETS, success_target=1.2,
                     estimate=estimate, travel_ok=lambda s: s <= 1.0, straight_end_m=1.0,
                     straight_end_at=straight_end_at if ends is not None else None,
                     arm_targets_at=aim if reaim else None)


def plate_at(across_m: float, into_m: float):
    """each_tick hook: the sensor reads contact while the face meets a plate there; once it
    stuck, it holds (the clutches open and the joints go unknown). In the grasp the fake's
    joints follow at the repositioning speed."""
    state = {'stuck': False, 'seen': []}

    def hook(robot: FakeRobot, out) -> None:
        if out.phase is Phase.GRASP:      # the fake's joints: no faster than a search move
            robot.joint_rate_radps = RAD_PER_M * SearchConfig().reposition_speed_mps
        if state['stuck'] or not robot.magnet:
            robot.grasp_lost = not state['stuck']
            return
        a, i = magnet_at(robot.joint)
        state['seen'].append((a, i))
        gap = into_m - i
        state['stuck'] = abs(a - across_m) <= 0.0175 and -0.015 <= gap <= 0.005
        robot.grasp_lost = not state['stuck']
    return hook, state


def trial(plan, hook, **cfg):
    robot = FakeRobot(grasp_sensor=True, grasp_lost=True)
    seq = Sequencer(SequencerConfig(**cfg))
    seq.setup(robot)
    ok, msg = seq.start(plan, robot.observe())
    assert ok, msg
    outputs, result = run(seq, robot, each_tick=hook)
    return seq, robot, outputs, result


def grasp_time_s(outputs) -> float:
    times = [t for t, out in outputs if out.phase is Phase.GRASP]
    return times[-1] - times[0]


# -- the pattern ---------------------------------------------------------------------------------
def test_the_pattern_sweeps_in_first_then_columns_nearest_first_within_its_bounds():
    cfg = SearchConfig(along_m=0.02, across_m=0.04, step_m=0.02, speed_mps=0.02)
    moves = search_segments(cfg)
    assert columns_m(cfg) == pytest.approx([0.02, -0.02, 0.04, -0.04])
    first = moves[0]
    assert (first.across_m, first.into_m, first.guarded) == (0.0, 0.02, True)
    assert first.speed_mps == cfg.speed_mps
    here = (0.0, 0.0)
    for move in moves:
        assert abs(move.across_m) <= cfg.across_m + 1e-12
        assert abs(move.into_m) <= cfg.along_m + 1e-12
        moved_across = not math.isclose(move.across_m, here[0])
        # across only backed off in front of the plate, never dragging the face over it
        if moved_across:
            assert not move.guarded and move.into_m == -cfg.along_m and here[1] == -cfg.along_m
        if move.guarded:      # the sweeps: slow, along the normal, from backed off to in
            assert not moved_across and move.into_m == cfg.along_m
            assert move.speed_mps == cfg.speed_mps
        here = (move.across_m, move.into_m)
    swept = sorted(m.across_m for m in moves if m.guarded)
    assert swept == pytest.approx([-0.04, -0.02, 0.0, 0.02, 0.04])
    # 1 s in, then per column 40 mm out and 40 mm in at 20 mm/s and up to 60 mm across
    # (the short moves' least ramp time adds a little)
    assert pattern_duration_s(cfg) == pytest.approx(1.0 + 4 * (2.0 + 0.04 / 0.06) + (
        0.02 + 0.04 + 0.06 + 0.08) / 0.06, rel=0.2)


def test_the_segments_are_cut_into_short_moves_along_them():
    cfg = SearchConfig(along_m=0.02, across_m=0.04, step_m=0.02, standoff_m=0.01)
    moves, segments = search_pattern(cfg), search_segments(cfg)
    points = [(m.across_m, m.into_m) for m in moves]
    for seg in segments:       # every segment's end is one of the moves
        assert min(math.dist(p, (seg.across_m, seg.into_m)) for p in points) < 1e-12
    here = cfg.start_m
    for move in moves:
        step = math.hypot(move.across_m - here[0], move.into_m - here[1])
        assert 0.0 < step <= (MAX_STEP_M if move.guarded else MAX_REPOSITION_STEP_M) + 1e-12
        here = (move.across_m, move.into_m)
    # the first sweep: along the normal only, from the standoff to along_m in
    first = [m for m in moves[:10] if m.guarded and m.across_m == 0.0]
    assert [m.into_m for m in first][:3] == pytest.approx([-0.008, -0.006, -0.004])


def test_from_a_standoff_the_first_sweep_starts_in_front_of_the_plate():
    cfg = SearchConfig(along_m=0.02, standoff_m=0.015, speed_mps=0.02)
    assert cfg.start_m == (0.0, -0.015)
    first = search_segments(cfg)[0]
    assert first.duration_s(cfg.start_m) == pytest.approx(0.035 / 0.02)
    with pytest.raises(ValueError, match='standoff_m'):
        SearchConfig(along_m=0.01, standoff_m=0.02)


def test_no_search_when_switched_off_and_bad_bounds_are_refused():
    assert search_pattern(SearchConfig(along_m=0.0)) == ()
    with pytest.raises(ValueError, match='along_m'):
        SearchConfig(along_m=-0.01)
    with pytest.raises(ValueError, match='speed_mps'):
        SearchConfig(speed_mps=0.0)
    with pytest.raises(ValueError, match='across_m'):
        SearchConfig(across_m=math.nan)


# -- the phase -----------------------------------------------------------------------------------
def test_a_plate_deeper_than_estimated_is_found_on_the_first_sweep_and_the_trial_succeeds():
    ends = []
    hook, state = plate_at(0.0, 0.012)
    seq, robot, outputs, result = trial(make_plan(ends=ends), hook)
    assert result.outcome == 'success', result
    found = [n for n in result.notes if 'found by the search' in n]
    assert found and '+0 mm across' in found[0]
    # held where the face met the plate (5 mm in front of it), give or take the contact
    # latency's travel (the arm goes back by it) at the fake's 60 mm/s, not at the sweep's end
    stop = magnet_at(robot.arm_cmd_log[-1])[1]
    assert 0.007 - 0.002 <= stop <= 0.0095
    assert max(i for _, i in state['seen']) < 0.012
    assert grasp_time_s(outputs) < 1.5
    # the straight drive's end is planned from the grasp the search found
    assert ends and ends[-1][1] == pytest.approx(stop, abs=0.0025)


def test_with_a_standoff_position_arm_holds_the_magnet_in_front_and_the_sweep_closes_it():
    aimed_at = []

    def recording_aim(base, offset=(0.0, 0.0)):
        aimed_at.append(offset)
        return aim(base, offset)
    plan = dataclasses.replace(make_plan(), arm_targets_at=recording_aim)
    hook, state = plate_at(0.0, 0.0)
    cfg = SearchConfig(standoff_m=0.02)
    seq, robot, outputs, result = trial(plan, hook, grasp_search=cfg)
    assert result.outcome == 'success', result
    assert aimed_at[0] == (0.0, -0.02)                      # position_arm's re-aim
    assert magnet_at(robot.arm_cmd_log[1])[1] == pytest.approx(-0.02)
    stop = magnet_at(robot.arm_cmd_log[-1])[1]
    assert -0.007 <= stop <= -0.002                         # met the plate's face
    assert grasp_time_s(outputs) < 2.0


def test_a_plate_beside_the_estimate_is_found_in_a_side_column():
    hook, state = plate_at(-0.03, 0.005)
    seq, robot, outputs, result = trial(make_plan(), hook)
    assert result.outcome == 'success', result
    across, _ = magnet_at(robot.arm_cmd_log[-1])
    assert across == pytest.approx(-0.02)
    # the +20 mm column came first, nothing beyond the column that found it
    assert max(a for a, _ in state['seen']) == pytest.approx(0.02, abs=1e-6)
    assert min(a for a, _ in state['seen']) >= -0.02 - 1e-6


def test_a_plate_outside_the_pattern_aborts_naming_the_search_and_never_moves_unclutched():
    hook, state = plate_at(0.1, 0.0)
    seq, robot, outputs, result = trial(make_plan(), hook)
    assert result.outcome == 'aborted' and result.aborted_in == 'grasp'
    assert 'handle plate not found: searched ±20 mm along / ±20 mm across' in result.reason
    assert all(abs(a) <= 0.02 + 1e-9 and abs(i) <= 0.02 + 1e-9 for a, i in state['seen'])
    assert robot.clutch_engaged and not robot.magnet


def test_a_clutch_reported_open_during_the_search_aborts_without_moving_the_arm():
    hook, _ = plate_at(0.1, 0.0)

    def open_clutch(robot, out):
        hook(robot, out)
        if seq_ref[0].trial.search is not None and seq_ref[0].trial.search.index >= 1:
            robot.clutch_engaged = False     # FakeRobot.move_arm asserts it is engaged
    robot = FakeRobot(grasp_sensor=True, grasp_lost=True)
    seq = Sequencer(SequencerConfig())
    seq_ref = [seq]
    seq.setup(robot)
    assert seq.start(make_plan(), robot.observe())[0]
    _, result = run(seq, robot, each_tick=open_clutch, max_s=20.0)
    assert result.aborted_in == 'grasp' and 'clutch open' in result.reason, result.reason


def test_from_the_operators_grasp_no_search_the_grasp_times_out_as_before():
    hook, _ = plate_at(0.1, 0.0)
    seq, robot, outputs, result = trial(make_plan(reaim=False), hook, grasp_timeout_s=1.0)
    assert result.aborted_in == 'grasp'
    assert 'grasp timed out after 1.0 s waiting for the grasp sensor to confirm contact' \
        in result.reason, result.reason
    assert robot.arm_cmd_log == [TARGETS]          # out at the pre-grasp pose, never again
    assert seq.trial.search is None


def test_the_search_switched_off_fails_the_grasp_as_before():
    hook, _ = plate_at(0.0, 0.012)
    cfg = dataclasses.replace(SearchConfig(), along_m=0.0)
    seq, robot, outputs, result = trial(make_plan(), hook, grasp_search=cfg, grasp_timeout_s=1.0)
    assert result.aborted_in == 'grasp' and 'grasp sensor to confirm contact' in result.reason


# -- the search's points, aimed by the re-aim's kinematics ---------------------------------------
def _door_plans():
    from door_opening_behavior.door_estimator import plan_trial
    from door_opening_behavior.kinematics import load_objects, load_robot
    objects, robot = load_objects(), load_robot()
    door = Pose2D(1.0, -1.5, 0.3)
    return {name: plan_trial(objects[name], robot, door, 0.5, 0.9, speed_mps=0.5,
                             accel_mps2=0.5) for name in ('human', 'human_left')}, door


@pytest.mark.parametrize('name', ['human', 'human_left'])
def test_a_plate_offset_aims_as_the_base_moved_the_other_way_along_the_door(name):
    """Aiming `offset` from the plate from a base pose is aiming at the plate from that base
    moved by -offset in the door's own frame (+X along the door, -Y into it, for either hinge):
    one inverse kinematics for the re-aim and the search."""
    plans, door = _door_plans()
    plan = plans[name]
    base = plan.grasp_pose.compose(Pose2D(0.002, -0.001, 0.004))
    for across, into in ((0.01, 0.0), (0.0, 0.005), (-0.012, -0.008)):
        in_door = base.relative_to(door)
        moved = door.compose(Pose2D(in_door.x_m - across, in_door.y_m + into, in_door.yaw_rad))
        want, got = plan.arm_targets_at(moved), plan.arm_targets_at(base, (across, into))
        assert want is not None and got is not None
        assert got == pytest.approx(want, abs=1e-9)
    assert plan.arm_targets_at(base, (0.2, 0.0)) is None       # off the plate, out of reach


def test_a_magnet_standoff_puts_the_planned_grasp_angles_in_front_of_the_plate():
    from door_opening_behavior.door_estimator import plan_trial
    from door_opening_behavior.kinematics import load_objects, load_robot
    objects, robot = load_objects(), load_robot()
    door = Pose2D(1.0, -1.5, 0.3)
    plain = plan_trial(objects['human'], robot, door, 0.5, 0.9, speed_mps=0.5, accel_mps2=0.5)
    held = plan_trial(objects['human'], robot, door, 0.5, 0.9, speed_mps=0.5, accel_mps2=0.5,
                      magnet_standoff_m=0.01)
    assert held.grasp_pose == plain.grasp_pose
    front = plain.arm_targets_at(plain.grasp_pose, (0.0, -0.01))
    assert {n: held.arm_targets[n] for n in front} == pytest.approx(front)
    assert held.arm_targets['base_yaw_joint'] != pytest.approx(plain.arm_targets['base_yaw_joint'])
