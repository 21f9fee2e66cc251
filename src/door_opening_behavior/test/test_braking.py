"""The drive_away's braking on its own, with plain numbers: the stopping margin, the speed ramp,
the latched first reason, and the stop condition."""

import numpy as np
import pytest

from door_opening_behavior.braking import (
    Braking,
    approach_speed_mps,
    next_speed_mps,
    stopping_margin_m,
    stopping_speed_mps,
)


def make(accel=1.0, lookahead=0.1, response=0.15, settled=0.01, timeout=3.0) -> Braking:
    return Braking(accel, lookahead, response, settled, timeout)


def test_stopping_margin_is_braking_distance_plus_the_travel_before_the_base_answers():
    b = make()
    assert b.stopping_margin_m(0.0) == 0.0
    # v^2 / 2a + v * (look-ahead + response) = 0.5 + 0.25
    assert b.stopping_margin_m(1.0) == pytest.approx(0.75)
    assert make(accel=0.5).stopping_margin_m(1.0) == pytest.approx(1.25)


def test_speed_ramps_to_the_top_speed_then_down_to_zero_once_braking():
    b = make()
    assert b.next_speed_mps(0.0, 1.0, 0.02) == pytest.approx(0.02)
    assert b.next_speed_mps(0.995, 1.0, 0.02) == 1.0          # capped at the top speed
    assert b.next_speed_mps(1.0, 0.2, 0.02) == pytest.approx(0.98)   # slows to a lower top
    b.begin(1.0, 'success target reached')
    assert b.next_speed_mps(1.0, 1.0, 0.02) == pytest.approx(0.98)
    assert b.next_speed_mps(0.01, 1.0, 0.02) == 0.0           # never below zero


def test_the_first_reason_to_brake_is_kept():
    b = make()
    assert not b.active and b.reason == ''
    b.begin(2.0, 'success target reached')
    b.begin(2.5, 'kinematic limit')
    assert b.active and b.since_s == 2.0 and b.reason == 'success target reached'


def test_at_rest_needs_a_zero_command_and_a_settled_measured_speed():
    b = make(settled=0.01)
    assert b.at_rest(0.0, 0.005) and b.at_rest(0.0, -0.01)
    assert not b.at_rest(0.0, 0.05)
    assert not b.at_rest(0.01, 0.0)


def test_braking_times_out_after_its_timeout_from_the_start_of_braking():
    b = make(timeout=3.0)
    assert not b.timed_out(100.0)                             # not braking: no timeout
    b.begin(1.0, 'kinematic limit')
    assert not b.timed_out(3.9)
    assert b.timed_out(4.1)


@pytest.mark.parametrize('top', [1.0, 0.5, 0.2])
def test_braking_on_the_margin_stops_a_prompt_base_before_the_limit(top):
    b, end_m, dt = make(), 1.0, 0.02
    s = v = 0.0
    for k in range(2000):
        if not b.active and s + b.stopping_margin_m(v) > end_m:
            b.begin(k * dt, 'kinematic limit')
        v = b.next_speed_mps(v, top, dt)
        s += v * dt
        if b.active and v == 0.0:
            break
    assert b.active and v == 0.0
    assert end_m - 0.3 < s <= end_m


@pytest.mark.parametrize('lag', [0.0, 0.25])
def test_the_stopping_speed_is_the_speed_whose_stopping_margin_fits(lag):
    for v in (0.0, 0.05, 0.3, 1.0):
        assert stopping_speed_mps(stopping_margin_m(v, 0.5, lag), 0.5, lag) == pytest.approx(v)
    assert stopping_speed_mps(-1.0, 0.5, lag) == 0.0


def test_the_speed_rule_on_arrays_is_the_scalar_rule_elementwise():
    # the planner's drive_time_s simulates many drives at once with the arrays
    speeds = np.array([0.0, 0.01, 0.5, 0.995, 1.0, 1.2])
    for braking in (False, True):
        flags = np.full(speeds.shape, braking)
        got = next_speed_mps(speeds, 1.0, flags, 0.02)
        assert list(got) == [next_speed_mps(float(v), 1.0, braking, 0.02) for v in speeds]
        assert list(stopping_margin_m(speeds, 0.7, 0.25)) == [
            stopping_margin_m(float(v), 0.7, 0.25) for v in speeds]


# -- the planned approach to the workspace limit ------------------------------------------------
def approach(top, *, margin=0.002, creep=0.005, settle=0.5, lag_s=0.0, end_m=1.0, dt=0.02,
             accel=0.5):
    """A base that follows the command `lag_s` late, driven by the planned speed from the room
    it measures now; returns where it comes to rest and the speeds commanded."""
    b = Braking(accel, 0.1, 0.15, 0.01, 3.0, margin, creep, settle)
    s, v, queue, commanded = 0.0, 0.0, [0.0] * int(round(lag_s / dt)), []
    for _ in range(5000):
        room = end_m - s
        if not b.active and room <= b.workspace_margin_m:
            b.begin(0.0, 'kinematic limit')
        v = b.next_speed_mps(v, top, dt, b.approach_speed_mps(room))
        commanded.append(v)
        queue.append(v)
        s += queue.pop(0) * dt
        if b.active and v == 0.0 and all(q == 0.0 for q in queue):
            break
    return s, commanded


@pytest.mark.parametrize('top', [1.0, 0.3])
@pytest.mark.parametrize('lag_s', [0.0, 0.1, 0.2])
def test_the_planned_approach_stops_within_a_millimetre_of_the_margin(top, lag_s):
    end_m, margin = 1.0, 0.002
    s, commanded = approach(top, margin=margin, lag_s=lag_s, end_m=end_m)
    # rest at the margin, overshooting it by no more than the creep speed over the lag and a tick
    assert end_m - margin - 0.001 <= s <= end_m - margin + 0.005 * (lag_s + 2 * 0.02)
    assert s < end_m
    assert 0.5 * top < max(commanded) <= top


def test_a_stop_triggered_once_at_the_stopping_distance_ends_well_short_of_it():
    """What the planned approach replaces: braking at full deceleration from the moment the
    stopping margin (which counts 0.25 s of lag) reaches the limit stops a prompt base some
    7 cm short at 0.3 m/s."""
    b, end_m, dt, s, v = make(accel=0.5), 1.0, 0.02, 0.0, 0.0
    for k in range(2000):
        if not b.active and s + b.stopping_margin_m(v) > end_m:
            b.begin(k * dt, 'kinematic limit')
        v = b.next_speed_mps(v, 0.3, dt)
        s += v * dt
        if b.active and v == 0.0:
            break
    assert end_m - s > 0.05
    assert end_m - approach(0.3)[0] < 0.003


def test_approach_speed_is_the_stopping_speed_far_out_then_room_over_settle_then_creep():
    # far from the limit: what stops in time at the deceleration after the lag
    assert approach_speed_mps(1.0, 0.5, 0.25, 0.005, 0.5) == pytest.approx(
        stopping_speed_mps(1.0, 0.5, 0.25))
    # the last centimetres close exponentially: room / settle
    assert approach_speed_mps(0.02, 0.5, 0.25, 0.005, 0.5) == pytest.approx(0.04)
    # never slower than the creep speed while room is left, zero once none is
    assert approach_speed_mps(0.0005, 0.5, 0.25, 0.005, 0.5) == 0.005
    assert approach_speed_mps(0.0, 0.5, 0.25, 0.005, 0.5) == 0.0
    assert approach_speed_mps(-0.01, 0.5, 0.25, 0.005, 0.5) == 0.0


def test_the_speed_limit_caps_the_ramp_even_before_braking():
    b = make()
    assert b.next_speed_mps(0.5, 1.0, 0.02, limit_mps=0.3) == 0.3
    assert b.next_speed_mps(0.1, 1.0, 0.02, limit_mps=0.3) == pytest.approx(0.12)
