"""What a PowerCube module's firmware version and Config word make the driver do."""

import pytest

from clutch_arm_driver.module_check import (
    POLL_POS_STATE_DIO,
    POLL_POSITION_AND_STATE,
    ConfigFlag,
    check_module,
    config_flag_names,
)


def test_a_plain_recent_module_is_used_as_it_is():
    check = check_module(12, 0x3518, ConfigFlag.BRAKE_PRESENT, watchdog_period_s=0.0)
    assert not check.refusal and check.poll == POLL_POS_STATE_DIO and not check.watchdog
    assert check.values()['config_flags'] == 'BRAKE_PRESENT'


@pytest.mark.parametrize('version,poll', [(0x2517, POLL_POSITION_AND_STATE),
                                          (0x2518, POLL_POS_STATE_DIO)])
def test_firmware_before_pos_state_dio_is_polled_with_two_reads(version, poll):
    assert check_module(12, version, 0, watchdog_period_s=0.0).poll == poll


@pytest.mark.parametrize('word,period,reason', [
    (ConfigFlag.DISABLE_ACK, 0.04, 'DISABLE_ACK'),
    (ConfigFlag.WATCHDOG_ENABLE, 0.0, 'watchdog_period_s is 0'),
])
def test_what_the_driver_cannot_work_with_is_refused_with_the_reason(word, period, reason):
    check = check_module(11, 0x3518, word, watchdog_period_s=period)
    assert reason in check.refusal and 'module 11' in check.refusal


def test_the_watchdog_is_enabled_only_where_configured_and_not_yet_on():
    assert check_module(1, 0x3518, 0, watchdog_period_s=0.04).enable_watchdog
    on = check_module(1, 0x3518, ConfigFlag.WATCHDOG_ENABLE, watchdog_period_s=0.04)
    assert on.watchdog and not on.enable_watchdog and not on.refusal
    assert check_module(1, 0x3518, ConfigFlag.SYNC_MOTION, watchdog_period_s=0).sync_motion
    assert config_flag_names(0) == 'none'
