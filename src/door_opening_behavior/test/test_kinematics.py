"""Door and drawer kinematics: hand-computed cases, FK/IK round trips, the closed-form prediction
against an independent step-and-bisect reference, and the documented limit reasons."""

import ast
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st
from kinematics_reference import walk_straight

from atrv_common.profiles import load_objects
from door_opening_behavior import kinematics as K
from door_opening_behavior.kinematics import ArmGeometry, DoorModel, DrawerModel

# The paper's numbers, spelled out: the hand computations below are in terms of them.
ARM = ArmGeometry(arm_m=0.43, hand_m=0.127)


def make_door(radius_m: float, **kwargs) -> DoorModel:
    """A door with a 0.03 m knob and eq. 9's success angle for a 0.66 m clearance."""
    return DoorModel(radius_m, 0.03, ARM, K.door_success_angle(radius_m, 0.66), **kwargs)


def make_drawer() -> DrawerModel:
    """The paper's drawer: 0.578 m travel, 0.03 m knob, success at 75 % of the travel."""
    return DrawerModel(0.578, 0.03, ARM, 0.75 * 0.578)


HUMAN = make_door(0.88)
L = 0.03 + 0.127                      # k + h
DEG = math.radians


def close(a, b, tol=1e-9):
    return abs(a - b) <= tol


# ---- hand-computed forward kinematics -------------------------------------------------------

def test_start_pose_theta3_zero_is_straight_out_from_the_handle():
    assert HUMAN.start_pose(0.0, 0.0) == pytest.approx((0.88, L + 0.43, 0.0))


def test_start_pose_theta3_ninety_puts_the_platform_beside_the_door_toward_the_hinge():
    x, y, phi = HUMAN.start_pose(DEG(90), DEG(30))
    assert (x, y, phi) == pytest.approx((0.88 - 0.43, L, DEG(30)))


def test_forward_door_at_ninety_degrees():
    # Door swung to 90 deg: the handle root is at (0, d); hand and arm now point along -X.
    x, y, phi = HUMAN.forward(DEG(90), 0.0, 0.0)
    assert (x, y, phi) == pytest.approx((-(L + 0.43), 0.88, DEG(90)))


def test_forward_matches_eq4_term_by_term():
    t1, t3, t4 = 0.3, -0.7, 1.1
    d, k, h, a = 0.88, 0.03, 0.127, 0.43
    x = d * math.cos(t1) - k * math.sin(t1) - h * math.sin(t1) - a * math.sin(t1 + t3)
    y = d * math.sin(t1) + k * math.cos(t1) + h * math.cos(t1) + a * math.cos(t1 + t3)
    assert HUMAN.forward(t1, t3, t4) == pytest.approx((x, y, t1 + t3 + t4))


def test_drawer_forward_and_start_pose():
    drawer = make_drawer()
    assert drawer.forward(0.2, 0.0, 0.0) == pytest.approx((0.0, L + 0.2 + 0.43, 0.0))
    assert drawer.start_pose(DEG(90), 0.0) == pytest.approx((-0.43, L, 0.0))


# ---- inverse kinematics ---------------------------------------------------------------------

def test_inverse_of_a_start_pose_is_the_shut_door():
    x, y, phi = HUMAN.start_pose(DEG(30), DEG(60))
    t1, t3, t4 = HUMAN.inverse(x, y, phi)
    assert close(t1, 0.0) and close(t3, DEG(30)) and close(t4, DEG(30))


def test_inverse_unreachable_and_garbage_return_none():
    assert HUMAN.inverse(5.0, 5.0, 0.0) is None
    assert HUMAN.inverse(0.0, 0.0, 0.0) is None
    assert HUMAN.inverse(math.nan, 0.5, 0.0) is None
    assert HUMAN.inverse(0.5, math.inf, 0.0) is None


def test_inverse_mirror_branch_is_selected_by_near():
    p = HUMAN.forward(DEG(20), DEG(40), 0.0)
    a = HUMAN.inverse(*p, near=(DEG(20), DEG(40)))
    assert a == pytest.approx((DEG(20), DEG(40), 0.0))
    # The mirrored solution: same platform pose, other side of the hinge-platform line.
    other = [s for s in (HUMAN._ik_branch(*p, sg) for sg in (1.0, -1.0)) if s is not None]
    mirror = max(other, key=lambda s: abs(s[0] - DEG(20)))
    b = HUMAN.inverse(*p, near=mirror[:2])
    assert b == pytest.approx(mirror)
    assert HUMAN.forward(*b) == pytest.approx(p)


joint = st.floats(min_value=-3.1, max_value=3.1)


@given(theta1=st.floats(min_value=0.0, max_value=2.0), theta3=joint, theta4=joint,
       radius=st.floats(min_value=0.3, max_value=2.5))
def test_fk_of_ik_is_identity_for_reachable_poses(theta1, theta3, theta4, radius):
    door = make_door(radius)
    pose = door.forward(theta1, theta3, theta4)
    # Keep away from the annulus boundary, where the two branches meet (singular).
    assume(abs(math.cos(theta3 - door.beta_rad)) > 1e-3)
    sol = door.inverse(*pose, near=(theta1, theta3))
    assert sol is not None
    assert door.forward(*sol) == pytest.approx(pose, abs=1e-9)
    assert sol[0] == pytest.approx(theta1, abs=1e-6)
    assert K._wrap(sol[1] - theta3) == pytest.approx(0.0, abs=1e-6)


@given(opening=st.floats(min_value=0.0, max_value=0.6), theta3=joint, theta4=joint)
def test_drawer_fk_of_ik_is_identity(opening, theta3, theta4):
    drawer = make_drawer()
    pose = drawer.forward(opening, theta3, theta4)
    assume(abs(math.cos(theta3)) > 1e-3)
    sol = drawer.inverse(*pose, near=(opening, theta3))
    assert drawer.forward(*sol) == pytest.approx(pose, abs=1e-9)
    assert sol[0] == pytest.approx(opening, abs=1e-6)


@pytest.mark.parametrize('t3,g', [(0, 0), (30, 60), (60, 30), (90, 90), (-30, 45)])
def test_ik_is_continuous_along_the_straight_path(t3, g):
    t3, g = DEG(t3), DEG(g)
    pred = HUMAN.predict_straight(t3, g)
    x0, y0, phi = HUMAN.start_pose(t3, g)
    near, prev = (0.0, t3), (0.0, t3, g - t3)
    for s in np.linspace(0.0, pred.travel_m * 0.999, 400):
        sol = HUMAN.inverse(x0 - s * math.sin(g), y0 + s * math.cos(g), phi, near=near)
        assert sol is not None
        steps = [abs(K._wrap(a - b)) for a, b in zip(sol, prev)]
        assert max(steps) < 0.1, (s, sol, prev)
        # The closed-form path state agrees with the step-by-step IK.
        assert HUMAN.opening_after(t3, g, float(s)) == pytest.approx(sol, abs=1e-7)
        near, prev = sol[:2], sol


@given(t3=st.floats(min_value=-1.3, max_value=1.7), g=st.floats(min_value=-1.5, max_value=2.0))
def test_ik_by_continuity_tracks_the_closed_form_on_random_straight_paths(t3, g):
    assume(abs(math.cos(t3 - HUMAN.beta_rad)) > 0.05)
    pred = HUMAN.predict_straight(t3, g)
    x0, y0, phi = HUMAN.start_pose(t3, g)
    near = (0.0, t3)
    for s in np.linspace(0.0, pred.travel_m, 60)[:-1]:
        sol = HUMAN.inverse(x0 - s * math.sin(g), y0 + s * math.cos(g), phi, near=near)
        closed = HUMAN.opening_after(t3, g, float(s))
        assert sol is not None and closed is not None
        assert sol[0] == pytest.approx(closed[0], abs=1e-7)
        assert K._wrap(sol[1] - closed[1]) == pytest.approx(0.0, abs=1e-7)
        near = sol[:2]


# ---- the straight-drive prediction ---------------------------------------------------------

def test_straight_out_from_the_handle_ends_with_the_arm_stretched_by_hand():
    # theta3 = 0, gamma = 0: the platform moves along +Y from (d, L + a). It leaves the workspace
    # when |p| = r1 + a, i.e. y = sqrt((r1 + a)^2 - d^2); hinge, wrist and platform are then
    # collinear, so theta1 = atan2(y, d) - beta.
    r1 = math.hypot(0.88, L)
    y_exit = math.sqrt((r1 + 0.43) ** 2 - 0.88 ** 2)
    expected = math.atan2(y_exit, 0.88) - math.atan2(L, 0.88)
    pred = HUMAN.predict_straight(0.0, 0.0)
    assert pred.limit == K.LIMIT_ARM_STRETCHED
    assert pred.max_opening == pytest.approx(expected, abs=1e-9)
    assert math.degrees(expected) == pytest.approx(38.2, abs=0.05)
    assert pred.travel_m == pytest.approx(y_exit - (L + 0.43), abs=1e-9)
    assert not pred.success


def test_symmetric_start_poses_mirror_the_drawer():
    # A drawer has no hinge: mirroring theta3 and gamma mirrors the path, same opening.
    drawer = make_drawer()
    for t3, g in [(20, 40), (45, 10), (60, 80)]:
        a = drawer.predict_straight(DEG(t3), DEG(g))
        b = drawer.predict_straight(DEG(-t3), DEG(-g))
        assert a.max_opening == pytest.approx(b.max_opening, abs=1e-12)
        assert a.limit == b.limit


def test_drawer_pulled_straight_follows_one_to_one_until_its_travel_end():
    drawer = make_drawer()
    pred = drawer.predict_straight(0.0, 0.0)
    assert pred.limit == K.LIMIT_DRAWER_END
    assert pred.max_opening == pytest.approx(0.578)
    assert pred.travel_m == pytest.approx(0.578)
    assert pred.success and pred.success_travel_m == pytest.approx(0.75 * 0.578)
    assert drawer.opening_after(0.0, 0.0, 0.3) == pytest.approx((0.3, 0.0, 0.0))
    assert drawer.opening_after(0.0, 0.0, 0.6) is None


def test_drawer_with_the_arm_already_square_to_the_slide_cannot_move_sideways():
    drawer = make_drawer()
    pred = drawer.predict_straight(DEG(90), DEG(30))
    assert (pred.limit, pred.max_opening, pred.travel_m) == (K.LIMIT_ARM_STRETCHED, 0.0, 0.0)


def test_gamma_pointing_at_the_hinge_closes_the_door():
    # From theta3 = 0, driving straight at the hinge makes theta4 = gamma > 90 deg: the arm
    # pushes the door into its frame, documented as `closing` with no travel.
    x0, y0, _ = HUMAN.start_pose(0.0, 0.0)
    gamma = math.atan2(x0, -y0)              # (-sin g, cos g) = -p0 / |p0|
    assert -math.sin(gamma) * x0 + math.cos(gamma) * y0 < 0
    pred = HUMAN.predict_straight(0.0, gamma)
    assert (pred.limit, pred.max_opening, pred.travel_m) == (K.LIMIT_CLOSING, 0.0, 0.0)
    assert HUMAN.opening_after(0.0, gamma, 0.01) is None


def test_door_closes_from_the_start_exactly_when_theta4_exceeds_ninety():
    # d theta1/ds = cos(theta4) / (r1 cos(theta3 - beta)).
    assert HUMAN.predict_straight(0.0, DEG(89)).max_opening > 0.5
    assert HUMAN.predict_straight(0.0, DEG(91)).limit == K.LIMIT_CLOSING
    assert HUMAN.predict_straight(0.0, DEG(91)).travel_m == 0.0
    # theta4 = 90 deg exactly (the paper's theta3 = 0, gamma = 90 case) still opens: the arm
    # swings about the momentarily fixed wrist first (Fig. 6 of the paper).
    assert HUMAN.predict_straight(0.0, DEG(90)).max_opening > DEG(90)


def test_a_hair_past_ninety_the_door_dips_into_its_frame_before_it_would_open():
    """theta3 = 0, gamma = 90 deg + delta (delta = 0.03 deg), cabinet (d = 0.39 m).

    By hand: shut door, wrist w0 = (d, L), arm along e = (0, 1), so p0 = w0 + a e; the drive
    direction is u = (-sin g, cos g), with u.e = cos g = -sin delta. Holding the door shut,
    |p(s) - w0|^2 = a^2 + 2 a s cos g + s^2 < a^2 for 0 < s < 2 a sin delta (0.45 mm): the
    platform comes closer to the wrist than the arm is long. Opening the door moves the wrist
    along t = (-sin beta, cos beta), toward p (e.t = cos beta > 0), shortening that distance
    further at the rate r1 cos beta = d per radian; so the chain can only close up by theta1 < 0.
    At mid-dip s = a sin delta the shortfall is a (1 - cos delta) ~ a delta^2 / 2, hence
    theta1 ~ -a delta^2 / (2 d) = -1.5e-7 rad. The frame forbids it: `closing` at travel 0,
    exactly as for gamma = 91 deg. The step reference probes its first step finer than this
    0.45 mm dip, or it would stride over it.
    """
    cabinet = make_door(0.39)
    a, d, delta = ARM.arm_m, 0.39, DEG(0.03)
    gamma = math.pi / 2 + delta
    assert 2 * a * math.sin(delta) == pytest.approx(0.45e-3, abs=0.01e-3)
    x0, y0, phi = cabinet.start_pose(0.0, gamma)
    s_mid = a * math.sin(delta)
    exact = cabinet.inverse(x0 - s_mid * math.sin(gamma), y0 + s_mid * math.cos(gamma), phi,
                            near=(0.0, 0.0))
    assert exact[0] == pytest.approx(-a * delta ** 2 / (2 * d), rel=0.05)
    pred = cabinet.predict_straight(0.0, gamma)
    assert (pred.limit, pred.max_opening, pred.travel_m) == (K.LIMIT_CLOSING, 0.0, 0.0)
    assert cabinet.opening_after(0.0, gamma, s_mid) is None
    ref, ref_s, reason = walk_straight(cabinet, 0.0, gamma)
    assert (ref, ref_s, reason) == (0.0, 0.0, 'close')
    # The same delta short of 90 deg opens (the wrist's distance grows from the start), and the
    # reference agrees there.
    short = cabinet.predict_straight(0.0, math.pi / 2 - delta)
    assert short.limit == K.LIMIT_ARM_STRETCHED and short.max_opening > DEG(110)
    assert walk_straight(cabinet, 0.0, math.pi / 2 - delta)[0] == pytest.approx(
        short.max_opening, abs=DEG(0.1))
    # The vectorised path (success maps) decides the edge the same way, element by element,
    # on both sides of +-90 deg.
    gammas = np.array([90 - 0.03, 90.0, 90 + 0.03, 91.0, -90 + 0.03, -90 - 0.03])
    arr = cabinet.straight_arrays(np.zeros(gammas.shape), np.radians(gammas))
    for i, g in enumerate(np.radians(gammas)):
        p = cabinet.predict_straight(0.0, float(g))
        assert (arr.limits()[i], float(arr.max_opening[i]), float(arr.travel_m[i])) == (
            p.limit, p.max_opening, p.travel_m)
    assert list(arr.limits()[[2, 3, 5]]) == [K.LIMIT_CLOSING] * 3
    assert np.all(arr.travel_m[[2, 3, 5]] == 0.0) and np.all(arr.max_opening[[0, 1, 4]] > 0.0)


def test_arm_already_stretched_stops_at_once():
    beta = HUMAN.beta_rad
    t3 = beta - math.pi / 2                  # arm points radially out from the hinge
    x, y, _ = HUMAN.start_pose(t3, t3)
    assert math.hypot(x, y) == pytest.approx(HUMAN.outer_m)
    pred = HUMAN.predict_straight(t3, t3)    # drive along the arm, outward
    assert (pred.limit, pred.max_opening, pred.travel_m) == (K.LIMIT_ARM_STRETCHED, 0.0, 0.0)
    # Driving back inward from that pose opens the door (the opening branch is taken).
    back = HUMAN.predict_straight(t3, t3 + math.pi * 0.9)
    assert back.max_opening > 0.0


def test_door_stop_ends_the_prediction_at_the_stop_angle():
    cabinet = make_door(0.39, stop_angle_rad=DEG(120))
    pred = cabinet.predict_straight(DEG(90), DEG(90))
    assert pred.limit == K.LIMIT_DOOR_STOP
    assert pred.max_opening == pytest.approx(DEG(120))
    assert cabinet.opening_after(DEG(90), DEG(90), pred.travel_m)[0] == pytest.approx(DEG(120))
    assert cabinet.opening_after(DEG(90), DEG(90), pred.travel_m + 0.01) is None


def test_arm_folded_when_driving_toward_the_hinge_from_beside_the_door():
    pred = HUMAN.predict_straight(DEG(90), DEG(60))
    assert pred.limit == K.LIMIT_ARM_FOLDED
    x0, y0, phi = HUMAN.start_pose(DEG(90), DEG(60))
    s = pred.travel_m
    r2 = math.hypot(x0 - s * math.sin(phi), y0 + s * math.cos(phi))
    assert r2 == pytest.approx(HUMAN.inner_m, abs=1e-9)


def test_peak_then_closing_is_where_theta4_reaches_ninety_degrees():
    # theta3 = -90, gamma = 20: the door peaks before the arm leaves its workspace.
    pred = HUMAN.predict_straight(DEG(-90), DEG(20))
    assert pred.limit == K.LIMIT_CLOSING and pred.travel_m > 0.05
    assert abs(math.cos(pred.end_joints[2])) < 1e-6
    before = HUMAN.opening_after(DEG(-90), DEG(20), pred.travel_m - 0.02)[0]
    after = HUMAN.opening_after(DEG(-90), DEG(20), pred.travel_m + 0.02)[0]
    assert before < pred.max_opening and after < pred.max_opening


def _check_against_reference(model, t3, g, tol):
    pred = model.predict_straight(t3, g)
    ref, ref_s, reason = walk_straight(model, t3, g)
    assert pred.max_opening == pytest.approx(ref, abs=tol), (t3, g, pred, reason)
    mapping = {'exit': (K.LIMIT_ARM_STRETCHED, K.LIMIT_ARM_FOLDED),
               'stop': (K.LIMIT_DOOR_STOP,), 'end': (K.LIMIT_DRAWER_END,),
               'close': (K.LIMIT_CLOSING,)}
    if pred.travel_m > 1e-3 and pred.limit != K.LIMIT_CLOSING:
        assert pred.limit in mapping[reason], (t3, g, pred, reason)
        assert pred.travel_m == pytest.approx(ref_s, abs=2e-3)


@pytest.mark.parametrize('radius', [0.39, 0.88, 1.79])
@pytest.mark.parametrize('t3', [0, 30, 60, 90])
@pytest.mark.parametrize('g', [0, 30, 60, 90])
def test_paper_grid_matches_the_step_reference_within_a_tenth_of_a_degree(radius, t3, g):
    door = make_door(radius, stop_angle_rad=DEG(120))
    _check_against_reference(door, DEG(t3), DEG(g), DEG(0.1))


@given(t3=st.floats(min_value=-1.5, max_value=2.0), g=st.floats(min_value=-1.5, max_value=2.5),
       radius=st.sampled_from([0.39, 0.88, 1.79, 1.2]))
@example(t3=0.0, g=math.radians(90.03), radius=0.39)   # the CI case: a sub-step closing dip
def test_random_starts_match_the_reference(t3, g, radius):
    door = make_door(radius)
    assume(abs(math.cos(t3 - door.beta_rad)) > 0.05)
    _check_against_reference(door, t3, g, DEG(0.1))


@given(t3=st.floats(min_value=-1.4, max_value=1.4), g=st.floats(min_value=-1.5, max_value=1.5))
def test_drawer_random_starts_match_the_reference(t3, g):
    drawer = make_drawer()
    _check_against_reference(drawer, t3, g, 1e-3)


def test_arrays_agree_with_scalar_predictions():
    t3 = np.radians(np.arange(0, 91, 15))
    g = np.radians(np.arange(0, 91, 15))
    tt, gg = np.meshgrid(t3, g, indexing='ij')
    arr = HUMAN.straight_arrays(tt, gg)
    for i, j in np.ndindex(tt.shape):
        p = HUMAN.predict_straight(tt[i, j], gg[i, j])
        assert arr.max_opening[i, j] == pytest.approx(p.max_opening)
        assert arr.limits()[i, j] == p.limit


def test_success_travel_is_where_the_opening_crosses_the_threshold():
    pred = HUMAN.predict_straight(DEG(30), DEG(60))
    assert pred.success
    at = HUMAN.opening_after(DEG(30), DEG(60), pred.success_travel_m)
    assert at[0] == pytest.approx(HUMAN.success_rad, abs=1e-9)
    assert HUMAN.opening_after(DEG(30), DEG(60), pred.success_travel_m - 0.01)[0] < at[0]


# ---- success criteria and config -----------------------------------------------------------

def test_success_thresholds_by_hand():
    objects = load_objects()
    assert K.success_threshold(objects['human']) == pytest.approx(math.acos(0.22 / 0.88))
    assert math.degrees(K.success_threshold(objects['human'])) == pytest.approx(75.52, abs=0.01)
    assert math.degrees(K.success_threshold(objects['cage'])) == pytest.approx(50.86, abs=0.01)
    assert K.success_threshold(objects['cabinet']) == pytest.approx(math.pi / 2, abs=1e-4)
    assert K.success_threshold(objects['drawer']) == pytest.approx(0.4335)
    assert K.door_success_angle(0.5, 0.66) == pytest.approx(math.pi / 2)


def test_config_holds_the_paper_objects_and_robot():
    objects = load_objects()
    assert set(objects) == {'cabinet', 'human', 'human_left', 'cage', 'drawer'}
    assert [objects[n].radius_m for n in ('cabinet', 'human', 'cage')] == [0.39, 0.88, 1.79]
    # human_left is the human door hinged on the other side, nothing else
    left, human = objects['human_left'], objects['human']
    assert left.hinge_side == 'left' and human.hinge_side == 'right'
    assert {**left.__dict__, 'name': 'human', 'hinge_side': 'right'} == human.__dict__
    assert objects['drawer'].travel_m == 0.578
    assert all(o.knob_m == 0.03 for o in objects.values())
    robot = K.load_robot()
    assert (robot.arm.arm_m, robot.arm.hand_m) == (0.43, 0.127)
    assert (robot.footprint_width_m, robot.footprint_length_m) == (0.81, 1.16)
    assert robot.mount_x_m < 0  # the arm is on the rear of the base


def test_models_reject_impossible_dimensions():
    with pytest.raises(ValueError):
        DoorModel(math.nan, 0.03, ARM, 1.0)
    with pytest.raises(ValueError):
        ArmGeometry(arm_m=0.0, hand_m=0.127)


def test_a_profiles_model_has_its_stop_and_success_threshold():
    objects = load_objects()
    cabinet = K.model_for(objects['cabinet'], ARM)
    assert (cabinet.radius_m, cabinet.stop_angle_rad) == (0.39, objects['cabinet'].stop_angle_rad)
    assert cabinet.success_rad == objects['cabinet'].success_angle_rad
    assert K.model_for('drawer', ARM).success_m == pytest.approx(0.75 * 0.578)


def test_platform_and_base_poses_round_trip_and_put_the_arm_behind():
    robot = K.load_robot()
    bx, by, yaw = robot.base_pose(1.0, 0.6, 0.0)
    # phi = 0: base faces +Y (away from the door), so the rear-mounted arm is at lower Y.
    assert yaw == pytest.approx(math.pi / 2)
    assert (bx, by) == pytest.approx((1.0, 0.6 - robot.mount_x_m))
    assert robot.platform_pose(bx, by, yaw) == pytest.approx((1.0, 0.6, 0.0))
    corners = robot.footprint(1.0, 0.6, 0.0)
    assert corners.shape == (4, 2)
    assert corners[:, 1].min() == pytest.approx(0.6 - (robot.footprint_length_m / 2
                                                       + robot.mount_x_m))


def test_core_modules_never_import_rclpy():
    """Every module but the node itself (the one that maps ROS onto the core)."""
    core = sorted(p for p in Path(K.__file__).parent.glob('*.py')
                  if p.name not in ('__init__.py', 'door_opener_node.py'))
    assert {'kinematics.py', 'planner.py', 'corrected.py'} <= {p.name for p in core}
    for path in core:
        name = path.name
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.split('.')[0] == 'rclpy' for n in names), name


@pytest.mark.parametrize('t3,g', [(0, 30), (30, 60), (60, 0), (-90, 20), (90, 90)])
def test_prediction_from_a_mid_drive_state_continues_the_straight_one(t3, g):
    # Re-planning from halfway along a straight drive, at the same heading, predicts the same
    # end: the closed form is consistent with its own path.
    t3, g = DEG(t3), DEG(g)
    for model in (HUMAN, make_drawer()):
        pred = model.predict_straight(t3, g)
        half = model.opening_after(t3, g, pred.travel_m / 2)
        if pred.travel_m == 0.0:
            continue
        rest = model.straight_from(half[0], half[1], g)
        assert float(rest.max_opening) == pytest.approx(pred.max_opening, abs=1e-9)
        assert float(rest.travel_m) == pytest.approx(pred.travel_m / 2, abs=1e-9)
        assert str(rest.limits()) == pred.limit


def test_drawer_driven_sideways_swings_the_arm_through_ninety_degrees():
    # theta3 = 0, gamma = 90: the platform moves along -X; the arm swings until it is square to
    # the slide (|x| = a), having pulled the drawer out by a (1 - cos 90 deg) = a.
    drawer = make_drawer()
    pred = drawer.predict_straight(0.0, DEG(90))
    assert pred.limit == K.LIMIT_ARM_STRETCHED
    assert pred.max_opening == pytest.approx(0.43)
    assert pred.travel_m == pytest.approx(0.43)


def test_non_finite_inputs_are_rejected_clearly():
    for args in ((math.nan, 0.0), (0.0, math.inf)):
        with pytest.raises(ValueError, match='finite'):
            HUMAN.predict_straight(*args)
        with pytest.raises(ValueError, match='finite'):
            HUMAN.straight_arrays(np.array([0.0, args[0]]), np.array([0.0, args[1]]))
    assert HUMAN.opening_after(0.0, 0.0, math.nan) is None
    assert HUMAN.opening_after(0.0, 0.0, -0.1) is None
