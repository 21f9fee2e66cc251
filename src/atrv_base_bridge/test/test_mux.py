"""CommandMux rules with time passed in: priorities, hold, timeouts, latch, rejection, limits."""

import math

import pytest

from atrv_base_bridge.mux import AUTONOMY, E_STOP, NONE, TELEOP, CommandMux, MuxConfig

CFG = MuxConfig(max_speed_mps=0.5, max_turn_radps=1.0, max_accel_mps2=1.0,
                max_turn_accel_radps2=2.0, cmd_timeout_s=0.25, teleop_timeout_s=0.3,
                teleop_hold_s=2.0)


def settle(mux, t, ticks=50, dt=0.05):
    out = None
    for i in range(ticks):
        out = mux.output(t + i * dt)
    return out


def test_autonomy_drives_when_alone():
    mux = CommandMux(CFG)
    mux.output(0.0)
    mux.offer(AUTONOMY, 0.3, 0.1, 0.0)
    out = mux.output(0.05)
    assert out.source == AUTONOMY
    assert out.v_mps == pytest.approx(0.05)  # 1 m/s^2 * 0.05 s ramp
    for i in range(2, 20):
        mux.offer(AUTONOMY, 0.3, 0.1, i * 0.05)
        out = mux.output(i * 0.05)
    assert (out.v_mps, out.w_radps) == pytest.approx((0.3, 0.1))


def test_teleop_wins_at_once_and_holds_autonomy_off():
    mux = CommandMux(CFG)
    mux.offer(AUTONOMY, 0.3, 0.0, 0.0)
    assert mux.select(0.0)[0] == AUTONOMY
    mux.offer(TELEOP, 0.0, 0.0, 0.1)
    mux.offer(AUTONOMY, 0.3, 0.0, 0.1)
    assert mux.select(0.1) == (TELEOP, 0.0, 0.0)
    # teleop stops at 0.1: stale after 0.3 s, autonomy still locked out until 0.1 + 2.0
    for t in (0.5, 1.0, 2.05):
        mux.offer(AUTONOMY, 0.3, 0.0, t)
        assert mux.select(t)[0] == NONE, t
    mux.offer(AUTONOMY, 0.3, 0.0, 2.11)
    assert mux.select(2.11)[0] == AUTONOMY


def test_each_source_times_out():
    mux = CommandMux(CFG)
    mux.offer(AUTONOMY, 0.3, 0.0, 0.0)
    assert mux.select(0.25)[0] == AUTONOMY
    assert mux.select(0.2501) == (NONE, 0.0, 0.0)
    mux.offer(TELEOP, 0.2, 0.0, 1.0)
    assert mux.select(1.29)[0] == TELEOP
    assert mux.select(1.31)[0] == NONE


def test_timeout_zero_is_immediate_not_ramped():
    mux = CommandMux(CFG)
    for i in range(20):
        mux.offer(AUTONOMY, 0.5, 1.0, i * 0.05)
        mux.output(i * 0.05)
    out = mux.output(0.95 + 0.3)
    assert (out.source, out.v_mps, out.w_radps) == (NONE, 0.0, 0.0)


def test_e_stop_latches_until_released_and_forgets_old_commands():
    mux = CommandMux(CFG)
    mux.offer(TELEOP, 0.3, 0.0, 0.0)
    mux.set_e_stop(True)
    mux.offer(TELEOP, 0.3, 0.0, 0.1)
    mux.offer(AUTONOMY, 0.3, 0.0, 0.1)
    out = mux.output(0.1)
    assert (out.source, out.v_mps) == (E_STOP, 0.0)
    assert settle(mux, 0.2, ticks=5).source == E_STOP
    mux.set_e_stop(False)
    assert mux.select(0.15)[0] == NONE  # the teleop command from before the release is void
    mux.offer(TELEOP, 0.3, 0.0, 0.2)
    assert mux.select(0.2)[0] == TELEOP
    assert mux.stats.e_stops == 1


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_rejected_and_counted(bad):
    mux = CommandMux(CFG)
    assert mux.offer(AUTONOMY, 0.2, 0.0, 0.0)
    assert not mux.offer(AUTONOMY, bad, 0.0, 0.1)
    assert not mux.offer(TELEOP, 0.0, bad, 0.1)
    assert mux.stats.rejected_non_finite == 2
    assert mux.select(0.1) == (AUTONOMY, 0.2, 0.0)  # the last good command still stands


def test_velocity_clamped_and_counted():
    mux = CommandMux(CFG)
    mux.offer(AUTONOMY, 9.0, -9.0, 0.0)
    assert mux.select(0.0) == (AUTONOMY, 0.5, -1.0)
    assert mux.stats.clamped == 1


def test_acceleration_limited_both_ways():
    mux = CommandMux(CFG)
    mux.output(0.0)
    t, v_prev = 0.0, 0.0
    for i in range(1, 30):
        t = i * 0.02
        cmd = 0.5 if i < 15 else -0.5
        mux.offer(AUTONOMY, cmd, cmd * 2, t)
        out = mux.output(t)
        assert abs(out.v_mps - v_prev) <= 1.0 * 0.02 + 1e-9
        v_prev = out.v_mps


def test_unknown_source_is_a_programming_error():
    with pytest.raises(ValueError):
        CommandMux(CFG).offer('joystick', 0.0, 0.0, 0.0)
