"""The handle-load model (load.py): the force of the object's inertia, damping and closer along
a planned path, and the speed profile that bounds it."""

import math

import numpy as np
import pytest

from atrv_common.profiles import load_objects
from door_opening_behavior.kinematics import load_robot, model_for
from door_opening_behavior.load import (
    ObjectLoad,
    arm_lever_m,
    path_profile,
    predicted_peak_force_n,
    speed_limits_mps,
)

OBJECTS = load_objects()


def test_a_door_leaf_turns_about_its_edge_and_a_drawer_slides():
    human = ObjectLoad.of(OBJECTS['human'])          # 20 kg, 0.93 m leaf, handle at 0.88 m
    assert human.inertia == pytest.approx(20.0 * 0.93 ** 2 / 3.0)
    assert human.lever_m == pytest.approx(0.88) and human.damping == pytest.approx(1.0)
    drawer = ObjectLoad.of(OBJECTS['drawer'])
    assert (drawer.inertia, drawer.damping, drawer.lever_m) == (5.0, 5.0, 1.0)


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
