"""base_bridge parameters: one typed list, validated without ROS, mapped onto the core's config."""

from __future__ import annotations

from typing import Any

from atrv_base_bridge.controller import ControllerConfig
from atrv_base_bridge.conversions import RflexScale
from atrv_base_bridge.mux import MuxConfig
from atrv_base_bridge.odometry import OdometryConfig
from atrv_common.params import ParameterError, ParamSpec

U32 = 2**32 - 1

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('port', 'string', '/dev/ttyUSB0', 'rFLEX serial device (or pyserial URL)'),
    ParamSpec('baudrate', 'int', 115200, 'serial baud rate',
              choices=(9600, 19200, 38400, 57600, 115200)),
    ParamSpec('autostart', 'bool', False,
              'configure and activate at start-up (no lifecycle manager needed)'),
    ParamSpec('hardware_id', 'string', 'atrv-rflex', 'hardware id in /diagnostics'),
    ParamSpec('distance_units_per_m', 'double', 143214.0,
              'rFLEX translation units per metre (calibrate per robot)', min=1.0, max=1e7),
    ParamSpec('angle_units_per_rad', 'double', 37781.0,
              'rFLEX rotation units per radian (calibrate per robot)', min=1.0, max=1e7),
    ParamSpec('max_speed_mps', 'double', 0.5, 'translational speed limit', min=0.0, max=3.0),
    ParamSpec('max_turn_radps', 'double', 1.0, 'rotational speed limit', min=0.0, max=5.0),
    ParamSpec('max_accel_mps2', 'double', 0.7,
              'translational acceleration limit (mux ramp and rFLEX accel field)',
              min=0.01, max=10.0),
    ParamSpec('max_turn_accel_radps2', 'double', 2.6,
              'rotational acceleration limit (mux ramp and rFLEX accel field)',
              min=0.01, max=20.0),
    ParamSpec('trans_torque', 'int', 30000, 'rFLEX translation torque field', min=0, max=U32),
    ParamSpec('rot_torque', 'int', 35000, 'rFLEX rotation torque field', min=0, max=U32),
    ParamSpec('cmd_timeout_s', 'double', 0.25,
              'zero velocity when no valid /cmd_vel arrived for this long', min=0.02, max=5.0),
    ParamSpec('teleop_timeout_s', 'double', 0.25,
              'a /teleop/cmd_vel older than this no longer drives', min=0.02, max=5.0),
    ParamSpec('teleop_hold_s', 'double', 2.0,
              'autonomy stays locked out this long after the last teleop message',
              min=0.0, max=60.0),
    ParamSpec('resend_period_s', 'double', 0.05,
              'set point resend period (>= 10 Hz: the rFLEX failsafe stops a silent host)',
              min=0.01, max=0.1),
    ParamSpec('report_period_s', 'double', 0.1, 'MOT_SYSTEM_REPORT period requested',
              min=0.01, max=1.0),
    ParamSpec('dio_report_period_s', 'double', 0.1,
              'DIO (bumper) report period requested, 0 = off', min=0.0, max=10.0),
    ParamSpec('status_period_s', 'double', 1.0,
              'SYS_STATUS poll period (polling too often overwhelms the controller)',
              min=0.2, max=60.0),
    ParamSpec('tx_stuffing', 'bool', True,
              'byte-stuff sent packets; false = never send 0x1B instead (nudged set points)'),
    ParamSpec('zero_speed_workaround', 'bool', False,
              'send speed 1 instead of 0 (some ATRV-Jr ignore a zero speed)'),
    ParamSpec('write_gap_s', 'double', 0.001,
              'minimum gap between writes (flooding breaks the rFLEX)', min=0.0, max=0.02),
    ParamSpec('reconnect_max_s', 'double', 1.0, 'longest reconnect backoff', min=0.05,
              max=30.0),
    ParamSpec('joystick_poll_period_s', 'double', 0.2,
              'poll the rFLEX joystick (JSTK_GET_STATE) this often; while its button 0 is held '
              'the joystick drives and autonomy is locked out (0: no joystick, never poll)',
              min=0.0, max=10.0),
    ParamSpec('odom_frame', 'string', 'odom', 'odometry frame id'),
    ParamSpec('base_frame', 'string', 'base_link', 'robot body frame id'),
    ParamSpec('odom_max_jump_m', 'double', 0.5,
              'a per-report distance step above this is rejected', min=0.001, max=100.0),
    ParamSpec('odom_max_jump_rad', 'double', 0.5,
              'a per-report bearing step above this is rejected', min=0.001, max=10.0),
    ParamSpec('odom_stale_s', 'double', 0.5,
              'no report for this long is a lost link: zero at the e-stop deceleration, '
              'source link_lost, a diagnostics error', min=0.05, max=10.0),
    ParamSpec('e_stop_decel_mps2', 'double', 2.0,
              'e-stop / bumper / lost-link stop: zero commanded at this deceleration '
              '(>= max_accel_mps2)', min=0.05, max=10.0),
    ParamSpec('e_stop_turn_decel_radps2', 'double', 4.0,
              'the same for rotation (>= max_turn_accel_radps2)', min=0.05, max=20.0),
    ParamSpec('e_stop_brake_timeout_s', 'double', 1.5,
              'the brake is set once odometry says the base is still, at the latest this long '
              'after the stop began (>= max_speed_mps / e_stop_decel_mps2)', min=0.0,
              max=10.0),
    ParamSpec('bumper_stop', 'bool', True,
              'a pressed bumper (DIO 0x40) stops the base as the e-stop does'),
    ParamSpec('bumper_latch', 'bool', True,
              'a bumper stop holds until /e_stop is released with the bumper clear '
              '(false: until the bumper lets go)'),
    ParamSpec('diagnostics_period_s', 'double', 1.0, '/diagnostics publish period',
              min=0.05, max=10.0),
)


def _check_stop_limits(values: dict[str, Any]) -> None:
    """An e-stop may not brake more gently than normal driving, nor set the brake before the
    ramp could have stopped the base from full speed."""
    for decel, accel in (('e_stop_decel_mps2', 'max_accel_mps2'),
                         ('e_stop_turn_decel_radps2', 'max_turn_accel_radps2')):
        if values[decel] < values[accel]:
            raise ParameterError(decel, f'{values[decel]} is below {accel} '
                                 f'({values[accel]}): an e-stop must stop faster than driving')
    ramp_s = values['max_speed_mps'] / values['e_stop_decel_mps2']
    if values['e_stop_brake_timeout_s'] < ramp_s:
        raise ParameterError('e_stop_brake_timeout_s',
                             f"{values['e_stop_brake_timeout_s']} s is shorter than the "
                             f'{ramp_s:.2f} s the ramp takes from max_speed_mps')


def controller_config(values: dict[str, Any]) -> ControllerConfig:
    """The core's config; raises ParameterError when the stop limits do not fit together."""
    _check_stop_limits(values)
    return ControllerConfig(
        scale=RflexScale(values['distance_units_per_m'], values['angle_units_per_rad']),
        mux=MuxConfig(
            max_speed_mps=values['max_speed_mps'],
            max_turn_radps=values['max_turn_radps'],
            max_accel_mps2=values['max_accel_mps2'],
            max_turn_accel_radps2=values['max_turn_accel_radps2'],
            cmd_timeout_s=values['cmd_timeout_s'],
            teleop_timeout_s=values['teleop_timeout_s'],
            teleop_hold_s=values['teleop_hold_s'],
        ),
        odometry=OdometryConfig(max_jump_m=values['odom_max_jump_m'],
                                max_jump_rad=values['odom_max_jump_rad']),
        resend_period_s=values['resend_period_s'],
        report_period_s=values['report_period_s'],
        dio_report_period_s=values['dio_report_period_s'],
        status_period_s=values['status_period_s'],
        joystick_poll_period_s=values['joystick_poll_period_s'],
        trans_torque_raw=values['trans_torque'],
        rot_torque_raw=values['rot_torque'],
        zero_speed_workaround=values['zero_speed_workaround'],
        tx_stuffing=values['tx_stuffing'],
        e_stop_decel_mps2=values['e_stop_decel_mps2'],
        e_stop_turn_decel_radps2=values['e_stop_turn_decel_radps2'],
        e_stop_brake_timeout_s=values['e_stop_brake_timeout_s'],
        bumper_stop=values['bumper_stop'],
        bumper_latch=values['bumper_latch'],
        link_lost_s=values['odom_stale_s'],
    )
