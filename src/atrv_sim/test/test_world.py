"""Plant-level tests of the MuJoCo world: MuJoCo alone, no ROS, run faster than real time."""

import dataclasses
import math
import threading

import mujoco
import numpy as np
import pytest

from atrv_common.config_files import config_file
from atrv_common.profiles import load_objects, load_robot_geometry
from atrv_description.urdf import robot_description_of
from atrv_sim.physics_plants import MagnetContact
from atrv_sim.world import (
    ARM_JOINTS,
    CLUTCHED_JOINTS,
    PhysicsConfig,
    World,
    build_mjcf,
    grasp_start_pose,
)

ROBOT = load_robot_geometry()
OBJECTS = load_objects()
HUMAN = OBJECTS['human']


def grasped_world(obj=HUMAN, theta3_deg=30.0, gamma_deg=30.0, physics=None) -> World:
    start = grasp_start_pose(ROBOT, obj, math.radians(theta3_deg), math.radians(gamma_deg))
    world = World(ROBOT, obj, physics, start=start)
    world.arm.set_magnet(True)
    world.step(5)
    assert world.arm.grasp_attached()
    return world


def open_clutches(world: World) -> None:
    for joint in CLUTCHED_JOINTS:
        world.arm.set_pin_retracted(joint, True)
    world.step(120)
    assert not any(world.arm.pin_locked(j) for j in CLUTCHED_JOINTS)


@pytest.mark.parametrize('name', sorted(OBJECTS))
def test_every_object_builds_and_the_start_pose_touches_the_plate(name):
    obj = OBJECTS[name]
    for theta3, gamma in ((0, 0), (30, 60), (60, 30)):
        world = World(ROBOT, obj, start=grasp_start_pose(ROBOT, obj, math.radians(theta3),
                                                         math.radians(gamma)))
        gap = world.site_pos('magnet') - world.site_pos('plate')
        assert float((gap ** 2).sum()) ** 0.5 < 1e-6
        assert world.opening() == 0.0
        assert world.snapshot()[world.object_joint][0] == 0.0


@pytest.mark.parametrize('robot', [ROBOT, dataclasses.replace(
    ROBOT, arm_length_m=0.5, hand_length_m=0.2, mount_x_m=-0.3, mount_y_m=0.1, mount_z_m=0.6,
    grasp_height_m=0.95)], ids=['robot.yaml', 'edited'])
def test_the_simulated_arm_is_the_robot_descriptions(robot):
    """MuJoCo's forward kinematics of the simulated arm and of the URDF (compiled with its fixed
    links kept) agree for any joint positions: same joints, axes, offsets and magnet."""
    sim = mujoco.MjModel.from_xml_string(build_mjcf(robot, HUMAN))
    urdf = robot_description_of(robot, driver_params=config_file('sim.yaml'))
    description = mujoco.MjModel.from_xml_string(urdf.replace(
        '<robot name="atrv">',
        '<robot name="atrv"><mujoco><compiler fusestatic="false"/></mujoco>', 1))
    sim_data, description_data = mujoco.MjData(sim), mujoco.MjData(description)
    frames = (('arm', 'arm_link'), ('wrist', 'wrist_link'), ('hand', 'hand_link'))
    for q in np.random.default_rng(5).uniform(-2.0, 2.0, (20, len(ARM_JOINTS))):
        for name, position in zip(ARM_JOINTS, q):
            sim_data.qpos[sim.joint(name).qposadr[0]] = position
            description_data.qpos[description.joint(name).qposadr[0]] = position
        mujoco.mj_kinematics(sim, sim_data)
        mujoco.mj_kinematics(description, description_data)
        for body, link in frames:
            assert sim_data.body(body).xpos == pytest.approx(
                description_data.body(link).xpos, abs=1e-9)
            assert sim_data.body(body).xmat == pytest.approx(
                description_data.body(link).xmat, abs=1e-9)
        assert sim_data.site('magnet').xpos == pytest.approx(
            description_data.body('magnet_link').xpos, abs=1e-9)


def test_the_model_has_the_files_dimensions():
    world = World(ROBOT, HUMAN)
    assert world.model.body('wrist').pos[0] == pytest.approx(-ROBOT.arm_length_m)
    assert world.model.site('magnet').pos[0] == pytest.approx(-ROBOT.hand_length_m)
    assert world.model.body('arm').pos[2] == pytest.approx(ROBOT.grasp_height_m)
    panel = world.model.geom('door_panel')
    assert 2 * panel.size[0] == pytest.approx(HUMAN.leaf_width_m)
    assert 2 * panel.size[2] == pytest.approx(HUMAN.leaf_height_m)
    assert world.model.jnt_range[world.model.joint('door_hinge').id][1] == \
        pytest.approx(HUMAN.stop_angle_rad, abs=1e-5)     # MJCF text: 6 significant digits


def test_bad_profiles_are_rejected_with_a_reason():
    with pytest.raises(ValueError, match='kind'):
        build_mjcf(ROBOT, dataclasses.replace(HUMAN, kind='window'))
    with pytest.raises(ValueError, match='pull'):
        build_mjcf(ROBOT, dataclasses.replace(HUMAN, opens_toward='push'))


def test_clutched_arm_holds_its_pose_under_the_door_load():
    world = grasped_world()
    motors = {j: world.arm.motor_angle_rad(j) for j in CLUTCHED_JOINTS}
    world.base.drive(0.05, 0.0)
    worst = 0.0
    for _ in range(150):       # 1.5 s: the rigid chain either stalls the base or breaks away
        world.step(10)
        for j in CLUTCHED_JOINTS:
            worst = max(worst, abs(world.arm.joint_angle_rad(j) - motors[j]))
    assert worst < math.radians(1.0)
    assert all(world.arm.pin_locked(j) for j in CLUTCHED_JOINTS)
    # a rigid arm cannot follow the door's arc: the magnet gives way instead of the joints
    assert any(e.kind == 'breakaway' for e in world.events)


def test_free_joint_swings_and_the_spring_returns_it_and_the_pin_relocks():
    world = World(ROBOT, HUMAN)
    arm = world.arm
    arm.set_pin_retracted('base_yaw_joint', True)
    arm.push_joint('base_yaw_joint', 0.6)   # the door pulls the arm away
    world.step(600)
    assert arm.joint_angle_rad('base_yaw_joint') == pytest.approx(0.6, abs=0.02)
    arm.set_pin_retracted('base_yaw_joint', False)
    world.step(200)
    assert not arm.pin_locked('base_yaw_joint')   # pin rests on the rim: out of tolerance
    arm.push_joint('base_yaw_joint', math.nan)    # let go: the spring takes over
    for _ in range(800):
        world.step(10)
        if arm.pin_locked('base_yaw_joint'):
            break
    assert arm.pin_locked('base_yaw_joint')
    assert abs(arm.joint_angle_rad('base_yaw_joint')) < math.radians(1.0)


def test_stuck_pin_never_releases_the_joint():
    world = World(ROBOT, HUMAN)
    world.arm.stuck_pins.add('wrist_yaw_joint')
    for joint in CLUTCHED_JOINTS:
        world.arm.set_pin_retracted(joint, True)
    world.step(200)
    assert world.arm.pin_locked('wrist_yaw_joint')
    assert not world.arm.pin_locked('base_yaw_joint')


def test_motor_moves_the_coupled_joint_and_not_the_free_one():
    world = World(ROBOT, HUMAN)
    world.arm.set_pin_retracted('wrist_yaw_joint', True)
    world.step(100)
    for joint in ARM_JOINTS:
        world.arm.drive_motor(joint, 0.2)
    world.step(50)
    assert world.arm.joint_angle_rad('base_yaw_joint') == pytest.approx(0.2, abs=0.005)
    assert world.arm.joint_angle_rad('wrist_pitch_joint') == pytest.approx(0.2, abs=0.005)
    # the free wrist is not carried by its motor, only pulled by its spring (lock angle 0.2)
    assert abs(world.arm.joint_angle_rad('wrist_yaw_joint') - 0.2) > 0.1
    assert not world.arm.pin_locked('wrist_yaw_joint')
    world.step(250)
    assert world.arm.joint_angle_rad('base_yaw_joint') == pytest.approx(0.2, abs=0.005)
    assert world.arm.joint_angle_rad('wrist_pitch_joint') == pytest.approx(0.2, abs=0.005)
    with pytest.raises(ValueError):
        world.arm.drive_motor('base_yaw_joint', math.inf)
    with pytest.raises(ValueError):
        world.base.drive(math.nan, 0.0)


def test_pulled_door_keeps_swinging_after_the_base_stops():
    world = grasped_world(theta3_deg=0.0, gamma_deg=30.0)
    open_clutches(world)
    for step in range(60):                       # ramp to 0.4 m/s, pull for ~0.3 s
        world.base.drive(min(0.4, 0.02 * step), 0.0)
        world.step(10)
    world.base.drive(0.0, 0.0)                   # stop and let go, as the paper's trials did
    world.arm.set_magnet(False)
    at_stop = world.opening()
    world.step(100)
    base_speed = world.snapshot()['base_x'][1], world.snapshot()['base_y'][1]
    assert math.hypot(*base_speed) < 0.05        # the base has stopped (its servo is stiff)
    peak = world.opening()
    for _ in range(100):
        world.step(10)
        peak = max(peak, world.opening())
    assert peak > at_stop + math.radians(3.0)


def test_magnet_holds_below_its_breakaway_force_and_lets_go_above_it():
    """Pulled through the rigid (clutched) chain, the grasp holds while the filtered magnet force
    is under the world's breakaway_force_n (times weak_magnet_factor while weak) and lets go in
    the step it passes it: the force, not the torque, limits this pull."""
    def pull_until_break(weak: bool) -> tuple[PhysicsConfig, float, float, float]:
        world = grasped_world()
        world.arm.magnet_weak = weak
        held_n = 0.0                                  # largest force the grasp still held
        for step in range(3000):
            if step % 10 == 0:                        # ramp to 0.2 m/s
                world.base.drive(min(0.2, 0.0005 * step), 0.0)
            world.step(1)
            if not world.arm.grasp_attached():
                break
            held_n = max(held_n, world.arm.grasp_force_n())
        event = next((e for e in world.events if e.kind == 'breakaway'), None)
        assert event is not None, 'the magnet never let go'
        force_n, torque_nm = (float(v) for v in event.detail.split()[::2])  # '153.0 N 5.37 Nm'
        return world.physics, held_n, force_n, torque_nm

    for weak in (False, True):
        physics, held_n, broke_n, broke_nm = pull_until_break(weak)
        strength = physics.weak_magnet_factor if weak else 1.0
        limit_n, limit_nm = physics.breakaway_force_n * strength, \
            physics.breakaway_torque_nm * strength
        assert 0.8 * limit_n < held_n <= limit_n, (weak, held_n, limit_n)
        assert limit_n < broke_n < 1.1 * limit_n, (weak, broke_n, limit_n)
        assert broke_nm < limit_nm, (weak, broke_nm, limit_nm)


def test_magnet_only_grasps_when_touching_the_plate():
    start = grasp_start_pose(ROBOT, HUMAN, 0.3, 0.3)
    far = type(start)(start.base_x_m, start.base_y_m + 0.1, start.base_yaw_rad,
                      start.base_yaw_joint_rad, start.wrist_yaw_joint_rad)
    world = World(ROBOT, HUMAN, start=far)
    world.arm.set_magnet(True)
    world.step(50)
    assert not world.arm.grasp_attached()
    world.reset(start)                            # on the plate: it grasps
    world.arm.set_magnet(True)
    world.step(20)
    assert world.arm.grasp_attached()
    world.arm.magnet_works = False
    world.reset(start)
    world.arm.set_magnet(True)
    world.step(20)
    assert not world.arm.grasp_attached()


@pytest.mark.parametrize('dx_m, dy_m, grasps', [
    (0.0, 0.0045, True),      # within the air gap in front of the plate
    (0.0, 0.007, False),      # beyond it
    (0.0, -0.012, True),      # pressed onto the plate within the mount's travel
    (0.0, -0.02, False),      # through it: no such arm pose in contact
    (0.016, 0.0, True),       # off centre, most of the face still on the plate
    (-0.016, 0.0, True),
    (0.021, 0.0, False),      # too near the plate's edge
])
def test_magnet_grasps_where_its_face_meets_the_plate(dx_m, dy_m, grasps):
    """The shut human door's plate faces +y: shifting the base moves the face off the plate's
    centre by the same amount, without tilting it."""
    start = grasp_start_pose(ROBOT, HUMAN, 0.0, 0.0)
    moved = dataclasses.replace(start, base_x_m=start.base_x_m + dx_m,
                                base_y_m=start.base_y_m + dy_m)
    world = World(ROBOT, HUMAN, start=moved)
    contact = world.arm.magnet_contact(world)
    assert contact.gap_m == pytest.approx(dy_m, abs=1e-4)
    assert abs(contact.across_m) == pytest.approx(abs(dx_m), abs=1e-4)
    world.arm.set_magnet(True)
    world.step(20)
    assert world.arm.grasp_attached() is grasps


def test_a_tilted_face_does_not_hold():
    cfg = PhysicsConfig()
    flat = MagnetContact(gap_m=0.0, across_m=0.0, up_m=0.0, tilt_rad=0.0)
    assert flat.why_not_touching(cfg) is None
    tilted = dataclasses.replace(flat, tilt_rad=cfg.magnet_tilt_rad * 1.1)
    assert 'tilted' in tilted.why_not_touching(cfg)
    assert dataclasses.replace(flat, tilt_rad=cfg.magnet_tilt_rad * 0.9).why_not_touching(
        cfg) is None


def test_pressing_onto_the_plate_does_not_tear_the_magnet_off():
    """An arm that carries on into the plate after the magnet stuck (a guarded move stopping)
    loads the mount's spring, not the grasp: pushed in twice as hard as the breakaway force,
    the grasp holds; the same force sideways tears it off."""
    for sideways, holds in ((False, True), (True, False)):
        world = grasped_world(theta3_deg=30.0, gamma_deg=60.0)
        plate = world.data.site('plate').xmat.reshape(3, 3)
        push = plate[:, 0] if sideways else -plate[:, 1]
        world.data.xfrc_applied[world.model.body('hand').id, 0:3] = \
            2.0 * world.physics.breakaway_force_n * push
        world.step(200)
        assert world.arm.grasp_attached() is holds


def test_an_arm_carrying_on_a_few_millimetres_after_the_magnet_stuck_does_not_tear_it_off():
    """The guarded search stops the arm a sensor latency after contact: the mount's bushing
    (the grasp weld's `grasp_solref`) takes up those millimetres; a centimetre still tears."""
    rate_radps = 0.036                        # ~20 mm/s at the magnet, the search's speed
    for sign in (1.0, -1.0):
        for steps, holds in ((60, True), (500, False)):      # ~1.2 mm, ~10 mm
            world = grasped_world(theta3_deg=30.0, gamma_deg=60.0)
            joint = 'base_yaw_joint'
            start = world.arm.motor_angle_rad(joint)
            for k in range(1, steps + 1):
                world.arm.drive_motor(joint, start + sign * rate_radps * k * world.dt_s)
                world.step(1)
            world.step(300)
            assert world.arm.grasp_attached() is holds, (sign, steps)


def test_plants_are_safe_to_call_from_emulator_threads_while_stepping():
    world = World(ROBOT, HUMAN)
    errors: list[BaseException] = []
    stop = threading.Event()

    def emulator() -> None:
        try:
            i = 0
            while not stop.is_set():
                world.arm.drive_motor('base_yaw_joint', 0.001 * (i % 100))
                world.arm.joint_angle_rad('wrist_yaw_joint')
                world.arm.pin_locked('base_yaw_joint')
                world.arm.set_pin_retracted('wrist_yaw_joint', i % 2 == 0)
                world.arm.stuck_pins.discard('base_yaw_joint')
                world.base.drive(0.1, 0.0)
                world.base.wheel_odometry()
                i += 1
        except BaseException as exc:  # noqa: BLE001 - reported by the assertion below
            errors.append(exc)

    thread = threading.Thread(target=emulator)
    thread.start()
    try:
        world.step(1500)
    finally:
        stop.set()
        thread.join(timeout=5)
    assert not errors
    distance, _ = world.base.wheel_odometry()
    assert distance > 0.05


def test_base_touching_the_wall_presses_the_front_bumper():
    """Base in front of the wall, facing it: driving forward presses the front bumper,
    reversing away lets it go (the arm, at the rear, would touch the wall before the base)."""
    from atrv_sim.world import StartPose

    world = World(ROBOT, HUMAN, start=StartPose(2.0, 1.0, -math.pi / 2))
    assert world.base.bumpers() == 0
    for v, bit in ((0.5, 1), (-0.5, 0)):
        world.base.drive(v, 0.0)
        world.step(3000)
        world.base.drive(0.0, 0.0)
        world.step(50)
        assert world.base.bumpers() == bit, f'after {v} m/s'
    assert ('wall', 'base') in world.collisions


def test_wheel_odometry_over_reads_by_the_slip_and_noise_is_seeded():
    physics = PhysicsConfig(wheel_slip_fraction=0.05, yaw_slip_fraction=0.2,
                            encoder_noise_m_per_sqrt_m=0.01, odometry_noise_seed=7)
    readings = []
    for _ in range(2):
        world = World(ROBOT, HUMAN, physics, start=grasp_start_pose(ROBOT, HUMAN, 0.0, 0.0))
        world.arm.set_magnet(False)
        y0 = world.snapshot()['base_y'][0]
        world.base.drive(0.5, 0.0)
        world.step(1000)
        world.base.drive(0.0, 0.5)
        world.step(1000)
        true_m = abs(world.snapshot()['base_y'][0] - y0)
        distance_m, bearing_rad = world.base.wheel_odometry()
        readings.append((distance_m, bearing_rad))
        turned = world.snapshot()['base_yaw'][0] - math.pi / 2
        assert distance_m == pytest.approx(1.05 * true_m, abs=0.03)
        assert bearing_rad == pytest.approx(1.2 * turned, rel=0.02)
    assert readings[0] == readings[1], 'the same seed, the same noise'
