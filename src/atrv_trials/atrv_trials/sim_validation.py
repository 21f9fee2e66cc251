"""The paper's Section IV.B experiment on the MuJoCo world, without ROS.

`straight_pull` puts the robot at a start pose (theta3(0), gamma), grasps the handle, opens the
clutches and drives the base slowly along a straight line until the magnet breaks away (the arm
stretched out), the base stalls (robot-door collision) or the drive is long enough. The opening
reported for comparison with the kinematics is the largest one reached while still attached (the
paper measured at the time of maximum displacement for the same reason: afterwards the door's
own momentum adds to it); the largest overall is reported too.

`straight_pull_rflex` runs the same trial on a `SimRig` paced by its `RealTimeLoop` (optionally
faster than real time), commanding the base only through the wire: rFLEX MOT_AXIS_SET_DIR
packets built with atrv_base_bridge's codec, written with pyserial to the rig's rFLEX pty and
resent at `command_hz` like the bridge, after the bridge's start-up (report request, brake
release); travel comes from the MOT_SYSTEM_REPORTs read back. The arm side (magnet, clutches)
still goes through the arm plant, and the opening is measured by a step hook on the physics
thread, so nothing is lost between two host cycles.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field

from atrv_common.profiles import ObjectProfile, RobotGeometry
from atrv_sim.world import (
    CLUTCHED_JOINTS,
    PhysicsConfig,
    StepHook,
    World,
    grasp_start_pose,
)

# The paper's Table 2: simulated vs predicted maximum opening, (max |deviation|, std) in degrees
PAPER_SIM_DEVIATION_DEG = {'cabinet': (5.5, 1.3), 'human': (4.2, 0.9), 'cage': (1.6, 0.5)}


@dataclass
class PullResult:
    theta3_rad: float
    gamma_rad: float
    max_opening_attached: float      # rad (door) or m (drawer)
    max_opening: float               # including what momentum added after release
    travel_m: float
    end_reason: str                  # breakaway, stall, travel, timeout, no_grasp
    collisions: set[tuple[str, str]] = field(default_factory=set)
    start_collision: bool = False
    peak_grasp_force_n: float = 0.0
    rflex_stats: dict = field(default_factory=dict)   # straight_pull_rflex: emulator counters
    real_time_factor: float = 0.0                      # straight_pull_rflex: achieved rate

    @property
    def door_collision(self) -> bool:
        return any(part in ('door', 'drawer') for part, _robot in self.collisions)


def straight_pull(robot: RobotGeometry, obj: ObjectProfile, theta3_rad: float, gamma_rad: float,
                  *, speed_mps: float = 0.05, accel_mps2: float = 0.2, max_travel_m: float = 5.0,
                  settle_s: float = 1.5, physics: PhysicsConfig | None = None,
                  world: World | None = None) -> PullResult:
    """Run one trial as fast as the machine allows (no pacing)."""
    start = grasp_start_pose(robot, obj, theta3_rad, gamma_rad)
    if world is None:
        world = World(robot, obj, physics, start=start)
    else:
        world.reset(start, 0.0)
    result = PullResult(theta3_rad, gamma_rad, 0.0, 0.0, 0.0, 'timeout')
    if world.collisions:
        result.start_collision = True
        result.collisions = set(world.collisions)
        result.end_reason = 'start_collision'
        return result
    arm, base = world.arm, world.base
    arm.set_magnet(True)
    world.step(20)
    if not arm.grasp_attached():
        result.end_reason = 'no_grasp'
        return result
    for joint in CLUTCHED_JOINTS:
        arm.set_pin_retracted(joint, True)
    world.step(int(0.15 / world.dt_s))
    dt = world.dt_s
    v = 0.0
    best = world.opening()
    stalled_s = 0.0
    limit_s = max_travel_m / speed_mps + 10.0
    t0 = world.time_s
    while world.time_s - t0 < limit_s:
        v = min(speed_mps, v + accel_mps2 * dt * 10)
        base.drive(v, 0.0)
        world.step(10)
        if not arm.grasp_attached():
            result.end_reason = 'breakaway'
            break
        best = max(best, world.opening())
        travel, _ = base.wheel_odometry()
        speed = world.data.actuator_velocity[world.model.actuator('drive').id]
        stalled_s = stalled_s + 10 * dt if (v >= speed_mps and speed < 0.2 * v) else 0.0
        if stalled_s > 1.0:
            result.end_reason = 'stall'
            break
        if travel > max_travel_m:
            result.end_reason = 'travel'
            break
    result.max_opening_attached = best
    result.travel_m = base.wheel_odometry()[0]
    result.collisions = set(world.collisions)   # while pulling; later ones are the door's swing
    base.drive(0.0, 0.0)
    arm.set_magnet(False)
    overall = best
    for _ in range(int(settle_s / (10 * dt))):
        world.step(10)
        overall = max(overall, world.opening())
    result.max_opening = overall
    result.peak_grasp_force_n = arm.peak_grasp_force_n
    return result


class _OpeningTracker(StepHook):
    """Largest opening while attached, and overall, seen on the physics thread."""

    def __init__(self) -> None:
        self.armed = False          # set once the magnet holds
        self.attached_best = 0.0
        self.overall = 0.0
        self.detached = False

    def after_step(self, world: World) -> None:
        if not self.armed:
            return
        opening = world.opening()
        self.overall = max(self.overall, opening)
        if self.detached:
            return
        if world.arm.grasp_attached():
            self.attached_best = max(self.attached_best, opening)
        else:
            self.detached = True

    def reset(self, world: World) -> None:
        self.__init__()


def straight_pull_rflex(robot: RobotGeometry, obj: ObjectProfile, theta3_rad: float,
                        gamma_rad: float, *, speed_mps: float = 0.05, accel_mps2: float = 0.2,
                        max_travel_m: float = 5.0, settle_s: float = 1.5,
                        physics: PhysicsConfig | None = None, rate: float = 5.0,
                        command_hz: float = 20.0, device_dir: str | None = None,
                        wall_timeout_s: float = 60.0) -> PullResult:
    """`straight_pull` with the base commanded through the rFLEX emulator on its pty.

    Speeds and accelerations are in simulated time. The emulator ramps and times out in wall
    time, so with `rate` x real time the accel sent is `accel_mps2 * rate` (the same sim-time
    ramp) and the command timeout (0.5 s wall) is kept by resending at `command_hz` wall."""
    import serial

    from atrv_base_bridge import codec
    from atrv_base_bridge.conversions import RflexScale, axis_command
    from atrv_sim.sim_rig import SimRig, SimRigConfig

    start = grasp_start_pose(robot, obj, theta3_rad, gamma_rad)
    result = PullResult(theta3_rad, gamma_rad, 0.0, 0.0, 0.0, 'timeout')
    with tempfile.TemporaryDirectory(prefix='atrv_rflexval_', dir=device_dir) as tmp:
        rig = SimRig(SimRigConfig(robot, obj, device_dir=tmp, real_time_rate=rate,
                                  physics=physics or PhysicsConfig(), start=start))
        world, arm = rig.world, rig.world.arm
        if world.collisions:
            rig.close()
            result.start_collision = True
            result.collisions = set(world.collisions)
            result.end_reason = 'start_collision'
            return result
        tracker = _OpeningTracker()
        world.hooks.append(tracker)
        cfg = rig.config.rflex
        scale = RflexScale(cfg.distance_units_per_m, cfg.angle_units_per_rad)
        port = None
        try:
            rig.start()
            port = serial.serial_for_url(str(rig.rflex_dev.link_path), baudrate=115200,
                                         timeout=0)
            decoder = codec.StreamDecoder()
            travel = [0.0, None]     # metres since the first report, first raw position

            def send(packet: codec.Packet) -> None:
                port.write(codec.encode_packet(packet))

            def read_reports() -> None:
                data = port.read(4096)
                for packet in decoder.feed(data):
                    msg = codec.parse_from_base(packet)
                    if isinstance(msg, codec.MotorReport) and msg.axis == 0:
                        if travel[1] is None:
                            travel[1] = msg.position
                        travel[0] = scale.distance_m(msg.position - travel[1])

            def command(v: float) -> None:
                send(codec.axis_set_dir(axis_command(0, v, accel_mps2 * rate, 0, scale)))
                send(codec.axis_set_dir(axis_command(1, 0.0, 1.0 * rate, 0, scale)))

            # the bridge's start-up: reports on, brake off, stand still
            send(codec.report_request(int(1e6 / command_hz), 0b11))
            send(codec.brake(False))
            command(0.0)
            with rig.loop.lock:
                arm.set_magnet(True)
                t_mag = world.time_s
            t_wall = time.monotonic()
            while world.time_s - t_mag < 0.05 and time.monotonic() - t_wall < 5.0:
                time.sleep(0.002)
            if not arm.grasp_attached():
                result.end_reason = 'no_grasp'
                return result
            with rig.loop.lock:
                for joint in CLUTCHED_JOINTS:
                    arm.set_pin_retracted(joint, True)
                tracker.armed = True
                t_pins = world.time_s
            while world.time_s - t_pins < 0.15:
                command(0.0)
                time.sleep(0.01)
            period = 1.0 / command_hz
            limit_s = max_travel_m / speed_mps + 10.0
            t0, wall0 = world.time_s, time.monotonic()
            next_cmd = 0.0
            last_travel, last_progress_t = 0.0, t0
            while True:
                now_wall = time.monotonic()
                if now_wall >= next_cmd:
                    command(speed_mps)
                    next_cmd = now_wall + period
                read_reports()
                t = world.time_s
                if tracker.detached:
                    result.end_reason = 'breakaway'
                    break
                # stall: the reported travel stops growing while driving at full speed
                ramp_s = speed_mps / accel_mps2
                if travel[0] - last_travel > 0.2 * speed_mps * 0.5:
                    last_travel, last_progress_t = travel[0], t
                elif t - t0 > ramp_s + 1.0 and t - last_progress_t > 1.5:
                    result.end_reason = 'stall'
                    break
                if travel[0] > max_travel_m:
                    result.end_reason = 'travel'
                    break
                if t - t0 > limit_s or now_wall - wall0 > wall_timeout_s:
                    break
                time.sleep(0.002)
            with rig.loop.lock:
                result.max_opening_attached = tracker.attached_best
                result.collisions = set(world.collisions)
            result.travel_m = travel[0]
            command(0.0)
            with rig.loop.lock:
                arm.set_magnet(False)
            t_end = world.time_s
            while world.time_s - t_end < settle_s and time.monotonic() - now_wall < 30.0:
                command(0.0)
                time.sleep(period)
            send(codec.brake(True))
            with rig.loop.lock:
                result.max_opening = max(tracker.overall, result.max_opening_attached)
                result.peak_grasp_force_n = arm.peak_grasp_force_n
            result.rflex_stats = rig.rflex.snapshot()
            result.real_time_factor = rig.loop.real_time_factor()
            return result
        finally:
            if port is not None:
                port.close()
            rig.close()


