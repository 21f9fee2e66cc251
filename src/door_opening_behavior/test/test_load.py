"""The handle-load model (load.py): the force of the object's inertia, damping and closer along
a planned path, and the speed profile that bounds it."""

import math

import numpy as np
import pytest

from atrv_common.profiles import load_objects
from door_opening_behavior.kinematics import load_robot, model_for
from door_opening_behavior.load import (
    CARRIED_MASS_KG,
    ObjectLoad,
    ahead_profile,
    arm_lever_m,
    path_profile,
    predicted_peak_force_n,
    speed_limits_mps,
    turn_accel_limit_radps2,
    turn_coupling_per_radps2,
)

OBJECTS = load_objects()


def test_a_door_leaf_turns_about_its_edge_and_a_drawer_slides():
    """The leaf as a plate hinged on its edge, the arm's wrist and hand riding on its handle."""
    human = ObjectLoad.of(OBJECTS['human'], carried_kg=0.0)  # 20 kg, 0.93 m leaf, handle 0.88 m
    assert human.inertia == pytest.approx(20.0 * 0.93 ** 2 / 3.0)
    assert human.lever_m == pytest.approx(0.88) and human.damping == pytest.approx(1.0)
    assert ObjectLoad.of(OBJECTS['human']).inertia == pytest.approx(
        human.inertia + CARRIED_MASS_KG * 0.88 ** 2)
    drawer = ObjectLoad.of(OBJECTS['drawer'], carried_kg=0.0)
    assert (drawer.inertia, drawer.damping, drawer.lever_m) == (5.0, 5.0, 1.0)
    assert ObjectLoad.of(OBJECTS['drawer']).inertia == pytest.approx(5.0 + CARRIED_MASS_KG)


def test_the_handle_force_adds_the_bend_the_ramp_the_damping_and_the_closer():
    load = ObjectLoad(inertia=2.0, damping=0.5, stiffness=3.0, lever_m=0.5)
    # q' = 1.5 /m, q'' = 4 /m^2 at 0.5 m/s, accelerating 0.2 m/s^2, opened 0.1:
    # q_dot = 0.75, q_ddot = 4 * 0.25 + 1.5 * 0.2 = 1.3 -> (2.6 + 0.375 + 0.3) / 0.5
    assert load.handle_force_n(0.1, 1.5, 4.0, 0.5, 0.2) == pytest.approx(6.55)
    # the bend's part grows with the square of the speed, the rest does not
    bend_only = ObjectLoad(2.0, 0.0, 0.0, 1.0)
    assert bend_only.handle_force_n(0.0, 1.0, 4.0, 1.0, 0.0) == pytest.approx(
        4.0 * bend_only.handle_force_n(0.0, 1.0, 4.0, 0.5, 0.0))
    # braking on a path that opens the object pulls the other way
    assert load.handle_force_n(0.0, 1.5, 0.0, 0.0, -1.0) == pytest.approx(-6.0)


def test_the_profile_of_a_quadratic_opening_has_its_slope_and_bend():
    s = np.linspace(0.0, 1.0, 51)
    prof = path_profile(s, 0.5 * 3.0 * s * s, 1.0, smooth_m=0.05)
    inner = (prof.travel_m > 0.15) & (prof.travel_m < 0.85)
    assert prof.rate_per_m[inner] == pytest.approx(3.0 * prof.travel_m[inner], abs=0.02)
    assert prof.bend_per_m2[inner] == pytest.approx(3.0, abs=0.05)


def test_the_speed_limit_keeps_the_predicted_force_under_its_bound_and_slows_ahead():
    """A path with a sharp bend halfway: unlimited at 1 m/s the bend needs far more than the
    bound; on the limited profile the predicted peak is within it, the speed is down before
    the bend (no faster than a stop at the set deceleration allows), and full elsewhere."""
    load = ObjectLoad.of(OBJECTS['cage'])
    s = np.linspace(0.0, 2.0, 201)
    opening = np.where(s < 1.0, 0.3 * s, 0.3 + 1.2 * (s - 1.0))       # q' 0.3 -> 1.2 /m
    prof = path_profile(s, opening, load.lever_m)
    accel = 1.0
    assert predicted_peak_force_n(load, prof, 1.0, 0.0) > 100.0
    limits = speed_limits_mps(load, prof, 50.0, accel, 1.0)
    assert predicted_peak_force_n(load, prof, limits, accel) <= 50.0 + 1e-6
    bend = int(np.argmin(limits))
    assert 0.9 < prof.travel_m[bend] < 1.1 and limits[bend] < 0.6
    assert limits[0] == pytest.approx(1.0) and limits[-1] == pytest.approx(1.0)
    dv2 = np.diff(limits ** 2) / np.diff(prof.travel_m)
    assert np.all(dv2 >= -2.0 * accel - 1e-6)          # the base can slow down in time


def test_a_bound_the_ramp_alone_would_exceed_leaves_a_creep_not_a_stop():
    load = ObjectLoad(inertia=10.0, damping=0.0, stiffness=0.0, lever_m=1.0)
    prof = path_profile(np.linspace(0.0, 1.0, 101), 5.0 * np.linspace(0.0, 1.0, 101), 1.0)
    limits = speed_limits_mps(load, prof, 20.0, 1.0, 1.0)     # I q' a = 50 N > 20 N
    assert np.all(limits > 0.0) and np.all(np.isfinite(limits))
    with pytest.raises(ValueError):
        speed_limits_mps(load, prof, 0.0, 1.0, 1.0)


def test_the_speed_limit_is_the_root_of_the_quadratic_bound():
    """I |q''| v^2 + c |q'| v = F d - I |q'| a exactly at the limit where nothing slows it
    (d the magnet's lever)."""
    load = ObjectLoad(inertia=3.0, damping=2.0, stiffness=0.0, lever_m=0.8)
    s = np.linspace(0.0, 1.0, 101)
    prof = path_profile(s, 2.0 * s * s, 0.5)              # q' = 4 s, q'' = 4
    limits = speed_limits_mps(load, prof, 30.0, 0.5, 5.0)
    k = int(np.argmin(limits))          # the backward pass lowers only the points before it
    rate, bend = abs(prof.rate_per_m[k]), abs(prof.bend_per_m2[k])
    v = limits[k]
    used = load.inertia * bend * v * v + load.damping * rate * v + load.inertia * rate * 0.5
    assert v < 5.0 and used == pytest.approx(30.0 * 0.5, rel=1e-6)   # F x the magnet's lever


def test_the_magnet_lever_is_the_arm_lines_distance_from_the_hinge():
    """With both arm joints free the link pushes along its own line: stretched straight away
    from the hinge that line passes through it (no lever: the magnet takes any force), square
    to the door it passes the hinge at the wrist's radius."""
    model = model_for(OBJECTS['human'], load_robot().arm)
    wx, wy = model.wrist(0.3)
    out = math.hypot(wx, wy)
    ux, uy = wx / out, wy / out
    a = model.arm.arm_m
    assert arm_lever_m(model, wx + a * ux, wy + a * uy, 0.3) == pytest.approx(0.0, abs=1e-9)
    assert arm_lever_m(model, wx - a * uy, wy + a * ux, 0.3) == pytest.approx(out)
    drawer = model_for(OBJECTS['drawer'], load_robot().arm)
    reach = drawer.knob_m + drawer.arm.hand_m + 0.1
    assert arm_lever_m(drawer, 0.0, reach + a, 0.1) == pytest.approx(1.0)       # along the slide
    assert arm_lever_m(drawer, a, reach, 0.1) == pytest.approx(0.0, abs=1e-9)   # square to it


def test_the_magnet_force_is_the_torque_over_the_lever():
    load = ObjectLoad(inertia=2.0, damping=0.0, stiffness=0.0, lever_m=0.9)
    s = np.linspace(0.0, 1.0, 101)
    near, far = path_profile(s, 0.5 * s, 0.1), path_profile(s, 0.5 * s, 0.9)
    # a ramp of 1 m/s^2 on q' 0.5: 1 N m, over a 0.1 m lever 10 N, over 0.9 m as at the handle
    assert predicted_peak_force_n(load, near, 0.0, 1.0) == pytest.approx(0.0)
    assert np.abs(near.magnet_force_n(load, 0.0, 1.0)).max() == pytest.approx(10.0)
    assert np.abs(far.magnet_force_n(load, 0.0, 1.0)).max() == pytest.approx(
        load.handle_force_n(0.0, 0.5, 0.0, 0.0, 1.0))


def _opening_with_mount_at(model, mx: float, my: float, link_m: float, near: float) -> float:
    """The opening at which the wrist is `link_m` from a mount at (mx, my) (bisection near
    `near`): the free arm link keeps its length."""
    def gap(q: float) -> float:
        wx, wy = model.wrist(q)
        return math.hypot(wx - mx, wy - my) - link_m
    lo, hi = near - 0.05, near + 0.05
    assert gap(lo) * gap(hi) < 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gap(lo) * gap(mid) > 0.0 else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize('phi', [-0.4, 0.3, 1.2])
def test_the_turn_coupling_is_how_far_the_mounts_sideways_shift_opens_the_door(phi):
    """A yaw acceleration alpha moves the mount (off the turning centre by r) at alpha z x r;
    the opening's acceleration per alpha is the opening's change per metre of the mount's shift
    along z x r, which the free link turns into the door's motion (found here from the link's
    fixed length, independently of the lever)."""
    robot = load_robot()
    model = model_for(OBJECTS['human'], robot.arm)
    q = 0.5
    wx, wy = model.wrist(q)
    mx, my = wx - 0.2, wy + math.sqrt(model.arm.arm_m ** 2 - 0.04)
    yaw = phi + math.pi / 2.0
    rx = math.cos(yaw) * robot.mount_x_m - math.sin(yaw) * robot.mount_y_m
    ry = math.sin(yaw) * robot.mount_x_m + math.cos(yaw) * robot.mount_y_m
    nx, ny = -ry, rx                                       # z x r
    eps = 1e-5
    q_shifted = _opening_with_mount_at(model, mx + eps * nx, my + eps * ny, model.arm.arm_m, q)
    expected = abs(q_shifted - q) / eps
    coupling = turn_coupling_per_radps2(model, (robot.mount_x_m, robot.mount_y_m), mx, my, phi, q)
    assert coupling == pytest.approx(expected, rel=1e-3)


def test_a_turn_adds_its_force_at_every_point_and_takes_its_share_of_the_budget():
    """The turn's term, I g alpha / lever, adds to the size of the force wherever the path
    runs, at any speed; where it alone exceeds the bound the rest of the load is held to the
    creep's tenth of the bound."""
    load = ObjectLoad(inertia=4.0, damping=0.0, stiffness=0.0, lever_m=1.0)
    s = np.linspace(0.0, 1.0, 101)
    prof = path_profile(s, 0.5 * s, 0.5, turn_per_radps2=0.25)
    # I g alpha / lever = 4 * 0.25 * 2 / 0.5 = 4 N with the base at rest
    assert predicted_peak_force_n(load, prof, 0.0, 1.0, turn_accel_radps2=2.0) == \
        pytest.approx(4.0)
    assert predicted_peak_force_n(load, prof, 0.0, 1.0, turn_accel_radps2=0.0) == 0.0
    calm = speed_limits_mps(load, prof, 10.0, 1.0, 1.0, turn_accel_radps2=0.0)
    turning = speed_limits_mps(load, prof, 10.0, 1.0, 1.0, turn_accel_radps2=2.0)
    assert np.all(turning <= calm + 1e-12)
    assert predicted_peak_force_n(load, prof, turning, 1.0, turn_accel_radps2=2.0) <= 10.0 + 1e-6
    bent = path_profile(s, s * s, 0.5, turn_per_radps2=0.25)
    swamped = speed_limits_mps(load, bent, 3.0, 1.0, 1.0, turn_accel_radps2=2.0)
    creep = speed_limits_mps(load, bent, 0.3, 1e-9, 1.0, turn_accel_radps2=0.0)
    assert np.all(swamped > 0.0) and swamped.max() < 0.5
    assert swamped.min() == pytest.approx(creep.min())


def test_the_speed_lets_the_base_follow_the_planned_curvature():
    """At kappa = 2 /m the turn rate cap of 1 rad/s allows 0.5 m/s; where the curvature flips
    from +2 to -2 /m the turn rate's change kappa' v^2 must stay within the turn acceleration."""
    load = ObjectLoad(inertia=1e-6, damping=0.0, stiffness=0.0, lever_m=1.0)
    s = np.linspace(0.0, 2.0, 401)
    heading = np.where(s < 1.0, 2.0 * s, 2.0 - 2.0 * (s - 1.0))
    prof = path_profile(s, 0.1 * s, 1.0, heading_rad=heading)
    limits = speed_limits_mps(load, prof, 50.0, 1.0, 1.0, turn_accel_radps2=2.6,
                              max_turn_rate_radps=1.0)
    steady = (prof.travel_m > 0.2) & (prof.travel_m < 0.7)
    assert limits[steady] == pytest.approx(0.5, abs=0.01)
    flip = int(np.argmax(np.abs(np.gradient(prof.curvature_per_m, prof.travel_m))))
    kappa_change = abs(np.gradient(prof.curvature_per_m, prof.travel_m)[flip])
    assert 0.9 < prof.travel_m[flip] < 1.1
    assert limits[flip] <= math.sqrt(2.6 / kappa_change) + 1e-9 and limits[flip] < 0.45


def test_the_path_ahead_straight_on_is_the_kinematics_straight_drive():
    """Driving straight on from the grasp the look-ahead's openings are the closed-form straight
    prediction's; on a turn the mount swings with the base and the door goes elsewhere."""
    robot = load_robot()
    model = model_for(OBJECTS['human'], robot.arm)
    theta3_0, gamma = math.radians(30.0), math.radians(30.0)
    x, y, phi = model.start_pose(theta3_0, gamma)
    ahead = ahead_profile(model, robot, x, y, phi, 0.0, 0.0, theta3_0, length_m=0.3)
    for s, q in zip(ahead.travel_m[::5], ahead.opening[::5]):
        if 0.05 < s < 0.25:                      # clear of the smoothing's ends
            assert q == pytest.approx(model.opening_after(theta3_0, gamma, s)[0], abs=2e-3)
    turning = ahead_profile(model, robot, x, y, phi, 2.0, 0.0, theta3_0, length_m=0.3)
    assert abs(turning.opening[-1] - ahead.opening[-1]) > 0.02
    assert turning.curvature_per_m[10:-10] == pytest.approx(2.0, abs=1e-6)


def test_a_turn_that_swings_the_arm_line_toward_the_hinge_slows_the_drive_before_it_does():
    """From the cage's 0/60 grasp a turn at -2 /m shortens the magnet's lever from 1.79 m to
    some 0.6 m within half a metre, the other way and straight on it stays long: the speed the
    load allows now (the turn cap aside) is lower on that turn only, while the lever here is
    still the same."""
    robot = load_robot()
    cage = OBJECTS['cage']
    model = model_for(cage, robot.arm)
    theta3_0 = 0.0
    x, y, phi = model.start_pose(theta3_0, math.radians(60.0))
    load = ObjectLoad.of(cage)

    def allowed(curvature: float) -> tuple[float, float, float]:
        ahead = ahead_profile(model, robot, x, y, phi, curvature, 0.0, theta3_0, 0.5)
        limit = speed_limits_mps(load, ahead, 50.0, 1.0, 1.0, max_turn_rate_radps=math.inf)
        return float(limit[0]), float(ahead.lever_m[0]), float(ahead.lever_m.min())

    (toward, lever_now, shortest), (straight, _, _), (away, _, _) = (
        allowed(-2.0), allowed(0.0), allowed(2.0))
    assert lever_now == pytest.approx(1.79, abs=0.01) and shortest < 0.8
    assert straight == pytest.approx(1.0) and away == pytest.approx(1.0)
    assert toward < 0.8


def test_the_turn_ramp_allowed_keeps_the_turns_share_of_the_force_under_the_bound():
    """I g alpha / lever = F: 4 kg m^2, g 0.25 per rad/s^2 and a 0.5 m lever give 2 N per rad/s^2,
    so a 3 N bound allows 1.5 rad/s^2; the floor and the base's own ramp bound it either side."""
    load = ObjectLoad(inertia=4.0, damping=0.0, stiffness=0.0, lever_m=1.0)
    assert turn_accel_limit_radps2(load, 0.25, 0.5, 3.0) == pytest.approx(1.5)
    assert turn_accel_limit_radps2(load, -0.25, 0.5, 3.0) == pytest.approx(1.5)
    assert turn_accel_limit_radps2(load, 0.25, 0.5, 0.1) == 0.5           # floor
    assert turn_accel_limit_radps2(load, 0.25, 0.5, 100.0) == 2.6         # the base's ramp
    assert turn_accel_limit_radps2(load, 0.0, 0.5, 3.0) == 2.6            # no coupling
