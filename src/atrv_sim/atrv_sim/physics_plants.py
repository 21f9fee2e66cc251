"""MuJoCo-backed BasePlant and ArmPlant (atrv_sim.plant interfaces) for the device emulators.

Threading: emulator threads call the public plant methods at any time; the physics thread calls
`before_step` / `after_step` around every `mj_step`. Public methods only write buffered set
points or read the last snapshot, each under the plant's own lock, so an emulator never touches
mjData and never waits for more than a copy. Set points take effect at the next physics step.
"""

from __future__ import annotations

import math
import random
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from atrv_sim.world import ARM_JOINTS, CLUTCHED_JOINTS, PLATE_HALF_M, PhysicsConfig, StepHook

if TYPE_CHECKING:
    from atrv_sim.world import World


class MujocoBasePlant(StepHook):
    """Skid-steer base: forward speed and yaw rate through velocity servos in the body frame.

    Wheel odometry integrates the body-frame forward speed and yaw rate as wheel encoders would
    see them on a skid-steer: the wheels turn more than the base moves (`wheel_slip_fraction`
    of the distance, `yaw_slip_fraction` of the turn: tyres scrub sideways when a skid-steer
    turns), plus encoder noise growing with the square root of the travel
    (`encoder_noise_m_per_sqrt_m`, `encoder_noise_rad_per_sqrt_rad`; seeded, so a run repeats).
    Bumpers: bit 0 while the base's front half touches the environment, bit 1 the rear half.
    """

    def __init__(self, world: World) -> None:
        self._lock = threading.Lock()
        self._v_mps = 0.0
        self._w_radps = 0.0
        self._distance_m = 0.0
        self._bearing_rad = 0.0
        self._bumpers = 0
        m = world.model
        self._act = {n: int(m.actuator(n).id) for n in ('drive', 'lateral', 'turn')}
        self._yaw_dof = world.vadr('base_yaw')
        cfg = world.physics
        self._slip = 1.0 + cfg.wheel_slip_fraction
        self._yaw_slip = 1.0 + cfg.yaw_slip_fraction
        self._noise_m = cfg.encoder_noise_m_per_sqrt_m
        self._noise_rad = cfg.encoder_noise_rad_per_sqrt_rad
        self._rng = random.Random(cfg.odometry_noise_seed)

    # -- BasePlant -------------------------------------------------------------------------
    def drive(self, v_mps: float, w_radps: float) -> None:
        if not (math.isfinite(v_mps) and math.isfinite(w_radps)):
            raise ValueError(f'non-finite base set point ({v_mps}, {w_radps})')
        with self._lock:
            self._v_mps, self._w_radps = float(v_mps), float(w_radps)

    def wheel_odometry(self) -> tuple[float, float]:
        with self._lock:
            return self._distance_m, self._bearing_rad

    def bumpers(self) -> int:
        with self._lock:
            return self._bumpers

    def step(self, dt_s: float) -> None:
        """No-op: the world steps the physics."""

    # -- physics thread ---------------------------------------------------------------------
    def set_touching(self, bits: int) -> None:
        with self._lock:
            self._bumpers = bits

    def reset(self, world: World) -> None:
        with self._lock:
            self._v_mps = self._w_radps = 0.0
            self._distance_m = self._bearing_rad = 0.0
            self._bumpers = 0
        self._rng.seed(world.physics.odometry_noise_seed)

    def before_step(self, world: World) -> None:
        with self._lock:
            v, w = self._v_mps, self._w_radps
        ctrl = world.data.ctrl
        ctrl[self._act['drive']] = v
        ctrl[self._act['lateral']] = 0.0
        ctrl[self._act['turn']] = w

    def after_step(self, world: World) -> None:
        d = world.data
        step_m = float(d.actuator_velocity[self._act['drive']]) * world.dt_s * self._slip
        turn_rad = float(d.qvel[self._yaw_dof]) * world.dt_s * self._yaw_slip
        if self._noise_m and step_m:
            step_m += self._rng.gauss(0.0, self._noise_m * math.sqrt(abs(step_m)))
        if self._noise_rad and turn_rad:
            turn_rad += self._rng.gauss(0.0, self._noise_rad * math.sqrt(abs(turn_rad)))
        with self._lock:
            self._distance_m += step_m
            self._bearing_rad += turn_rad


@dataclass(frozen=True)
class MagnetContact:
    """Where the magnet's face is relative to the handle plate's outer face.

    `gap_m` along the plate's normal (positive in front of the plate, negative "into" it: the
    simulator has no contact between the two, so a face behind the surface stands for one
    pressed onto it through the mount's spring travel), `across_m` / `up_m` of the face centre
    from the plate centre along the plate, `tilt_rad` between the face and the plate.
    """

    gap_m: float
    across_m: float
    up_m: float
    tilt_rad: float

    def why_not_touching(self, cfg: PhysicsConfig) -> str | None:
        """None when the face holds the plate: within the air gap the magnet pulls across (or
        pressed within the mount's travel), its centre inside the plate by the edge margin (so
        most of the face is on steel), and tilted no more than the mount's bushing takes up."""
        if not -cfg.magnet_mount_travel_m <= self.gap_m <= cfg.magnet_gap_m:
            return f'gap {self.gap_m * 1000:.1f} mm'
        inside = PLATE_HALF_M - cfg.magnet_edge_margin_m
        if abs(self.across_m) > inside or abs(self.up_m) > inside:
            return f'off centre {self.across_m * 1000:.1f} / {self.up_m * 1000:.1f} mm'
        if self.tilt_rad > cfg.magnet_tilt_rad:
            return f'tilted {math.degrees(self.tilt_rad):.1f} deg'
        return None

    def describe(self) -> str:
        return (f'gap {self.gap_m * 1000:.1f} mm, off centre {self.across_m * 1000:.1f} / '
                f'{self.up_m * 1000:.1f} mm, tilt {math.degrees(self.tilt_rad):.1f} deg')


class MujocoArmPlant(StepHook):
    """Motors, pin clutches, return springs and the magnet grasp of the arm.

    Per clutched joint: the motor side is the last `drive_motor` set point; while the pin is
    fully in, an equality constraint holds the joint at the motor angle. Retracting the pin frees
    the joint at once; the joint's own stiffness (spring reference = motor angle) pulls it back.
    The pin re-enters (over `pin_travel_s`) only while the joint is within `lock_tolerance_rad` of
    the motor angle. wrist_pitch_joint has no clutch: its motor always holds it.

    Magnet: while on and its face meets the handle plate (`MagnetContact.touching`), a weld
    fixes the hand to the door at the current relative pose (theta2 = 0). Its constraint force
    (pull-off and shear; pressing onto the plate does not count) and torque are low-passed;
    above the breakaway force or torque (times `weak_magnet_factor` while `magnet_weak`) the
    weld lets go and a `breakaway` event is emitted. Switching it off emits
    `released` with the grasp's peak filtered force and torque: the margin to breakaway. After a
    breakaway it grasps again only once the face has come off the plate or been switched off.

    Faults, as on KinematicArm: `stuck_pins` (joints whose pin does not move), `magnet_works`.
    """

    def __init__(self, world: World, joint_names: Sequence[str] = ARM_JOINTS,
                 clutched_joints: Sequence[str] = CLUTCHED_JOINTS) -> None:
        cfg = world.physics
        self.joint_names = tuple(joint_names)
        self.clutched = set(clutched_joints)
        self.pin_travel_s = cfg.pin_travel_s
        self.lock_tolerance_rad = cfg.lock_tolerance_rad
        self.stuck_pins: set[str] = set()
        self.magnet_works = True
        self.magnet_weak = False
        self._cfg = cfg
        self._lock = threading.Lock()
        m = world.model
        self._qadr = {j: world.qadr(j) for j in self.joint_names}
        self._clutch_eq = {j: int(m.equality(f'clutch_{j}').id) for j in self.joint_names}
        self._push_eq = {j: int(m.equality(f'push_{j}').id) for j in self.joint_names}
        self._grasp_eq = int(m.equality('grasp').id)
        self._hand = int(m.body('hand').id)
        self._target = int(m.eq_obj2id[self._grasp_eq])
        self._magnet_site = int(m.site('magnet').id)
        self._plate_site = int(m.site('plate').id)
        face = np.array(m.site_pos[self._magnet_site], dtype=float)
        self._face_in_hand = face / np.linalg.norm(face)   # the face looks along the hand
        self._init_state()

    def _init_state(self) -> None:
        self._motor = {j: 0.0 for j in self.joint_names}
        self._retract = {j: False for j in self.joint_names}
        self._held: dict[str, float] = {}
        self._magnet_on = False
        # physics-thread state
        self._pin_pos = {j: 1.0 for j in self.joint_names}
        self._coupled = {j: True for j in self.joint_names}
        self._attached = False
        self._rearmed = True
        self._force_n = 0.0
        self._torque_nm = 0.0
        self._grasp_peak = (0.0, 0.0)     # this grasp's filtered force, torque
        # snapshot for readers
        self._joint = {j: 0.0 for j in self.joint_names}
        self._locked = {j: True for j in self.joint_names}
        self._attached_snap = False
        self.peak_grasp_force_n = 0.0

    # -- ArmPlant ---------------------------------------------------------------------------
    def drive_motor(self, joint: str, angle_rad: float) -> None:
        if joint not in self._motor:
            raise KeyError(f'unknown joint {joint!r}')
        if not math.isfinite(angle_rad):
            raise ValueError(f'non-finite motor angle for {joint}: {angle_rad}')
        with self._lock:
            self._motor[joint] = float(angle_rad)

    def motor_angle_rad(self, joint: str) -> float:
        with self._lock:
            return self._motor[joint]

    def joint_angle_rad(self, joint: str) -> float:
        with self._lock:
            return self._joint[joint]

    def set_pin_retracted(self, joint: str, retracted: bool) -> None:
        with self._lock:
            if joint in self.clutched:
                self._retract[joint] = bool(retracted)

    def pin_locked(self, joint: str) -> bool:
        with self._lock:
            return self._locked[joint]

    def set_magnet(self, on: bool) -> None:
        with self._lock:
            self._magnet_on = bool(on)

    def grasp_attached(self) -> bool:
        with self._lock:
            return self._attached_snap

    def grasp_force_n(self) -> float:
        """Low-passed force through the magnet (0 when not attached)."""
        with self._lock:
            return self._force_n if self._attached_snap else 0.0

    def push_joint(self, joint: str, angle_rad: float | None) -> None:
        """Hold a free joint at `angle_rad` (None or NaN lets go; the spring takes over)."""
        if joint not in self._motor:
            raise KeyError(f'unknown joint {joint!r}')
        with self._lock:
            if angle_rad is None or not math.isfinite(angle_rad):
                self._held.pop(joint, None)
            else:
                self._held[joint] = float(angle_rad)

    def step(self, dt_s: float) -> None:
        """No-op: the world steps the physics."""

    # -- physics thread ---------------------------------------------------------------------
    def reset(self, world: World) -> None:
        with self._lock:
            self._init_state()
            for j in self.joint_names:  # motors start where the joints are: no jump at reset
                self._motor[j] = self._joint[j] = float(world.data.qpos[self._qadr[j]])
        world.data.eq_active[self._grasp_eq] = 0
        self.before_step(world)

    def before_step(self, world: World) -> None:
        m, d = world.model, world.data
        with self._lock:
            motor = dict(self._motor)
            retract = dict(self._retract)
            held = dict(self._held)
            magnet_on = self._magnet_on and self.magnet_works
        stuck = frozenset(self.stuck_pins)
        rate = world.dt_s / self.pin_travel_s
        for j in self.joint_names:
            q = float(d.qpos[self._qadr[j]])
            m.eq_data[self._clutch_eq[j], 0] = motor[j]
            m.qpos_spring[self._qadr[j]] = motor[j]
            if j in self.clutched and j not in stuck:
                pin = self._pin_pos[j]
                if retract[j]:
                    pin = max(0.0, pin - rate)
                elif abs(q - motor[j]) <= self.lock_tolerance_rad:
                    pin = min(1.0, pin + rate)   # else it rests on the rim until aligned
                self._pin_pos[j] = pin
            coupled = self._pin_pos[j] >= 1.0
            self._coupled[j] = coupled
            d.eq_active[self._clutch_eq[j]] = 1 if coupled else 0
            push = (not coupled) and j in held
            if push:
                m.eq_data[self._push_eq[j], 0] = held[j]
            d.eq_active[self._push_eq[j]] = 1 if push else 0
        self._update_grasp(world, magnet_on)

    def magnet_contact(self, world: World) -> MagnetContact:
        """The magnet face against the plate now (physics thread)."""
        d = world.data
        plate = d.site_xmat[self._plate_site].reshape(3, 3)
        offset = d.site_xpos[self._magnet_site] - d.site_xpos[self._plate_site]
        face = d.xmat[self._hand].reshape(3, 3) @ self._face_in_hand
        facing = float(np.clip(-face @ plate[:, 1], -1.0, 1.0))
        return MagnetContact(gap_m=float(offset @ plate[:, 1]),
                             across_m=float(offset @ plate[:, 0]),
                             up_m=float(offset @ plate[:, 2]), tilt_rad=math.acos(facing))

    def _update_grasp(self, world: World, magnet_on: bool) -> None:
        if not magnet_on:
            self._rearmed = True
            if self._attached:
                peak = f'peak {self._grasp_peak[0]:.1f} N {self._grasp_peak[1]:.2f} Nm'
                self._detach(world)
                world.emit('grasp', f'released ({peak})')
            return
        if self._attached:
            return
        contact = self.magnet_contact(world)
        touching = contact.why_not_touching(self._cfg) is None
        if not self._rearmed:
            # after a breakaway: again only once the face has come off the plate
            self._rearmed = not touching
            return
        if touching:
            self._attach(world)
            world.emit('grasp', f'attached: {contact.describe()}')

    def _attach(self, world: World) -> None:
        """Weld the hand to the object exactly where it is now (no jump on attach)."""
        m, d = world.model, world.data
        point = d.site_xpos[self._magnet_site]
        b1, b2 = self._hand, self._target
        data = m.eq_data[self._grasp_eq]
        data[0:3] = d.xmat[b2].reshape(3, 3).T @ (point - d.xpos[b2])
        data[3:6] = d.xmat[b1].reshape(3, 3).T @ (point - d.xpos[b1])
        q1_inv = np.zeros(4)
        mujoco.mju_negQuat(q1_inv, d.xquat[b1])
        rel = np.zeros(4)
        mujoco.mju_mulQuat(rel, q1_inv, d.xquat[b2])
        data[6:10] = rel
        data[10] = 1.0
        d.eq_active[self._grasp_eq] = 1
        self._attached = True
        self._force_n = self._torque_nm = 0.0
        self._grasp_peak = (0.0, 0.0)

    def _detach(self, world: World) -> None:
        world.data.eq_active[self._grasp_eq] = 0
        self._attached = False
        self._force_n = self._torque_nm = 0.0

    def after_step(self, world: World) -> None:
        d = world.data
        if self._attached:
            n = d.nefc
            rows = np.flatnonzero((d.efc_type[:n] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
                                  & (d.efc_id[:n] == self._grasp_eq))
            if rows.size >= 6:
                # pressing the face onto the plate is taken up by the mount's spring travel:
                # only pull-off and shear count towards breakaway
                pull = np.array(d.efc_force[rows[0:3]])
                normal = d.site_xmat[self._plate_site].reshape(3, 3)[:, 1]
                pull -= max(0.0, float(pull @ normal)) * normal
                force = float(np.linalg.norm(pull))
                torque = float(np.linalg.norm(d.efc_force[rows[3:6]]))
                alpha = min(1.0, world.dt_s / self._cfg.breakaway_filter_s)
                self._force_n += alpha * (force - self._force_n)
                self._torque_nm += alpha * (torque - self._torque_nm)
                self.peak_grasp_force_n = max(self.peak_grasp_force_n, self._force_n)
                self._grasp_peak = (max(self._grasp_peak[0], self._force_n),
                                    max(self._grasp_peak[1], self._torque_nm))
                strength = self._cfg.weak_magnet_factor if self.magnet_weak else 1.0
                if (self._force_n > self._cfg.breakaway_force_n * strength
                        or self._torque_nm > self._cfg.breakaway_torque_nm * strength):
                    detail = f'{self._force_n:.1f} N {self._torque_nm:.2f} Nm'
                    self._detach(world)
                    self._rearmed = False
                    world.emit('breakaway', detail)
        q = d.qpos
        with self._lock:
            for j in self.joint_names:
                self._joint[j] = float(q[self._qadr[j]])
                self._locked[j] = self._pin_pos[j] >= 1.0
            self._attached_snap = self._attached
