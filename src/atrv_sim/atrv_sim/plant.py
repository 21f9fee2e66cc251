"""The seam between device emulators and whatever moves: a kinematic stand-in or MuJoCo.

Each emulator speaks its wire protocol outside and touches the physical world only through one
of these narrow interfaces, the way firmware sees a motor and an encoder. The kinematic plants
here let the emulators run (and be tested) without the MuJoCo world; `atrv_sim.world` provides
the same interfaces backed by physics. Angles in rad, distances in m, time in s.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from typing import Protocol


class BasePlant(Protocol):
    """The ATRV drive train as the rFLEX controller sees it."""

    def drive(self, v_mps: float, w_radps: float) -> None:
        """Apply the controller's (already ramp-limited) translational/rotational set point."""

    def wheel_odometry(self) -> tuple[float, float]:
        """Cumulative (distance_m, bearing_rad) as the wheel encoders measure it."""

    def bumpers(self) -> int:
        """Bumper switches pressed now: bit 0 front, bit 1 rear."""


class ArmPlant(Protocol):
    """The arm's joints, clutches and magnet as the PowerCube modules and the I/O board see them.

    Joint names are those of /joint_states (docs/architecture.md). The motor side is what a
    PowerCube module drives and its encoder reads; the joint side follows it only while the
    clutch pin is in.
    """

    joint_names: Sequence[str]

    def drive_motor(self, joint: str, angle_rad: float) -> None:
        """Set the motor-side angle (the module's own ramp has already shaped it)."""

    def joint_angle_rad(self, joint: str) -> float:
        """True joint angle (ground truth; not visible to a motor-side encoder when free)."""

    def set_pin_retracted(self, joint: str, retracted: bool) -> None:
        """Energise (True) or release (False) the clutch solenoid of `joint`."""

    def pin_locked(self, joint: str) -> bool:
        """Pin-lock sensor: True when the pin is fully in and the joint coupled to its motor."""

    def set_magnet(self, on: bool) -> None:
        """Electromagnet on the end effector."""

    def grasp_attached(self) -> bool:
        """True while the magnet holds the handle plate."""

    def step(self, dt_s: float) -> None:
        """Advance the plant's own dynamics (springs, pin travel); a no-op for physics-backed plants
        that the world steps itself."""


class KinematicBase:
    """Unicycle base that tracks its set point exactly; stands in for MuJoCo in driver tests."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._v = 0.0
        self._w = 0.0
        self.distance_m = 0.0
        self.bearing_rad = 0.0
        self.x_m = 0.0
        self.y_m = 0.0
        self.bumper_bits = 0   # what the base touches (bit 0 front, 1 rear); set by a test

    def bumpers(self) -> int:
        return self.bumper_bits

    def drive(self, v_mps: float, w_radps: float) -> None:
        with self._lock:
            self._v, self._w = v_mps, w_radps

    def wheel_odometry(self) -> tuple[float, float]:
        with self._lock:
            return self.distance_m, self.bearing_rad

    def step(self, dt_s: float) -> None:
        with self._lock:
            self.distance_m += self._v * dt_s
            self.x_m += self._v * dt_s * math.cos(self.bearing_rad)
            self.y_m += self._v * dt_s * math.sin(self.bearing_rad)
            self.bearing_rad += self._w * dt_s


class KinematicArm:
    """Motor, pin clutch and torsion spring per joint, without contact physics.

    Engaged: the joint follows the motor. Pin retracted: the joint is free; an external pose
    can be imposed with `push_joint` (a test's stand-in for the door pulling it) and, when
    released, the spring returns it to the lock angle (the motor angle) with a first-order lag.
    The pin re-enters only within `lock_tolerance_rad` of the lock angle, after `pin_travel_s`.
    """

    def __init__(self, joint_names: Sequence[str], *, pin_travel_s: float = 0.08,
                 lock_tolerance_rad: float = math.radians(1.0),
                 spring_time_constant_s: float = 0.3,
                 clutched_joints: Sequence[str] | None = None) -> None:
        self.joint_names = tuple(joint_names)
        self.clutched = set(clutched_joints if clutched_joints is not None else joint_names)
        self.pin_travel_s = pin_travel_s
        self.lock_tolerance_rad = lock_tolerance_rad
        self.spring_tau_s = spring_time_constant_s
        self._lock = threading.Lock()
        self.motor = {j: 0.0 for j in self.joint_names}
        self.joint = {j: 0.0 for j in self.joint_names}
        self._retract_cmd = {j: False for j in self.joint_names}
        self._pin_pos = {j: 1.0 for j in self.joint_names}  # 1 = fully in, 0 = fully out
        self._held: dict[str, float] = {}
        self.stuck_pins: set[str] = set()
        self.magnet_on = False
        self.magnet_works = True

    def drive_motor(self, joint: str, angle_rad: float) -> None:
        with self._lock:
            self.motor[joint] = angle_rad

    def joint_angle_rad(self, joint: str) -> float:
        with self._lock:
            return self.joint[joint]

    def set_pin_retracted(self, joint: str, retracted: bool) -> None:
        with self._lock:
            if joint in self.clutched:
                self._retract_cmd[joint] = retracted

    def pin_locked(self, joint: str) -> bool:
        with self._lock:
            return self._pin_pos[joint] >= 1.0

    def set_magnet(self, on: bool) -> None:
        with self._lock:
            self.magnet_on = on

    def grasp_attached(self) -> bool:
        with self._lock:
            return self.magnet_on and self.magnet_works

    def push_joint(self, joint: str, angle_rad: float | None) -> None:
        """Hold a free joint at `angle_rad` (None lets go, and the spring takes over)."""
        with self._lock:
            if angle_rad is None:
                self._held.pop(joint, None)
            else:
                self._held[joint] = angle_rad

    def step(self, dt_s: float) -> None:
        with self._lock:
            rate = dt_s / self.pin_travel_s
            for j in self.joint_names:
                coupled = self._pin_pos[j] >= 1.0
                if coupled:
                    self.joint[j] = self.motor[j]
                elif j in self._held:
                    self.joint[j] = self._held[j]
                else:
                    alpha = min(1.0, dt_s / self.spring_tau_s)
                    self.joint[j] += alpha * (self.motor[j] - self.joint[j])
                if self._retract_cmd[j]:
                    if j not in self.stuck_pins:
                        self._pin_pos[j] = max(0.0, self._pin_pos[j] - rate)
                elif j not in self.stuck_pins:
                    aligned = abs(self.joint[j] - self.motor[j]) <= self.lock_tolerance_rad
                    if aligned:  # otherwise the pin rests on the rim until the spring aligns it
                        self._pin_pos[j] = min(1.0, self._pin_pos[j] + rate)
                    if self._pin_pos[j] >= 1.0:
                        self.joint[j] = self.motor[j]
