"""Raw rFLEX units <-> SI, through per-robot scale factors (they must be calibrated)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from atrv_base_bridge.codec import U32_MAX, AxisCommand

_I32_SPAN = 1 << 32


@dataclass(frozen=True)
class RflexScale:
    """Conversion factors; full-size ATRV defaults (docs/hardware-protocols.md)."""

    distance_units_per_m: float = 143214.0
    angle_units_per_rad: float = 37781.0

    def distance_raw(self, metres: float) -> int:
        return int(round(metres * self.distance_units_per_m))

    def angle_raw(self, radians: float) -> int:
        return int(round(radians * self.angle_units_per_rad))

    def distance_m(self, raw: int) -> float:
        return raw / self.distance_units_per_m

    def angle_rad(self, raw: int) -> float:
        return raw / self.angle_units_per_rad

    def units_per_si(self, axis: int) -> float:
        return self.distance_units_per_m if axis == 0 else self.angle_units_per_rad


def battery_volts(volts_raw: int) -> float:
    """SYS_STATUS voltage field to volts (reference §4: raw / 100 + 1.2)."""
    return volts_raw / 100.0 + 1.2


def battery_raw(volts: float) -> int:
    return max(0, int(round((volts - 1.2) * 100.0)))


def wrap_delta_i32(new: int, old: int) -> int:
    """Difference of two signed 32-bit counters, correct across wrap-around."""
    delta = (new - old) % _I32_SPAN
    return delta - _I32_SPAN if delta >= _I32_SPAN // 2 else delta


def to_i32(value: int) -> int:
    value %= _I32_SPAN
    return value - _I32_SPAN if value >= _I32_SPAN // 2 else value


def axis_command(axis: int, velocity_si: float, accel_si: float, torque_raw: int,
                 scale: RflexScale, *, zero_speed_workaround: bool = False) -> AxisCommand:
    """An MOT_AXIS_SET_DIR set point from a signed SI velocity (m/s or rad/s).

    `zero_speed_workaround`: one ATRV-Jr kept its last speed when told 0; it obeys 1 (a few
    micrometres per second), so a zero speed goes out as raw 1.
    """
    if not (math.isfinite(velocity_si) and math.isfinite(accel_si)):
        raise ValueError(f'non-finite set point {velocity_si}, {accel_si}')
    units = scale.units_per_si(axis)
    speed = min(U32_MAX, int(round(abs(velocity_si) * units)))
    accel = min(U32_MAX, int(round(abs(accel_si) * units)))
    if speed == 0 and zero_speed_workaround:
        speed = 1
    return AxisCommand(axis=axis, speed_raw=speed, accel_raw=accel,
                       torque_raw=min(U32_MAX, max(0, int(torque_raw))),
                       forward=velocity_si >= 0.0)
