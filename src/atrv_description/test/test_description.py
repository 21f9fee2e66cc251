"""The URDF against its sources (robot.yaml, the arm driver's params) and against the
kinematics the behaviour plans and estimates with: the magnet that the URDF's chain puts
somewhere must be where door_opening_behavior says it is for the same joint positions."""

from __future__ import annotations

import dataclasses
import math
import subprocess

import mujoco
import numpy as np
import pytest
import yaml
from urdf_parser_py.urdf import URDF

from atrv_common.config_files import config_file, package_share_dir
from atrv_common.profiles import load_object, load_robot_geometry, read_ros_parameters
from atrv_description.chain import (
    ArmChain,
    ArmJoint,
    arm_chain,
    joint_transform,
    link_positions,
    urdf_joints,
)
from atrv_description.urdf import (
    ARM_JOINTS,
    PACKAGE,
    robot_description,
    robot_description_of,
    xacro_file,
)
from door_opening_behavior.approach import Pose2D
from door_opening_behavior.conversions import paper_to_joints
from door_opening_behavior.door_estimator import plan_trial
from door_opening_behavior.kinematics import load_robot, model_for

GEOMETRY = load_robot_geometry()
TEXT = robot_description()
ROBOT = URDF.from_xml_string(TEXT)
CHAIN = [('arm_mount_joint', 'fixed', 'base_link', 'arm_mount_link'),
         ('base_yaw_joint', 'revolute', 'arm_mount_link', 'arm_link'),
         ('wrist_yaw_joint', 'revolute', 'arm_link', 'wrist_link'),
         ('wrist_pitch_joint', 'revolute', 'wrist_link', 'hand_link'),
         ('magnet_joint', 'fixed', 'hand_link', 'magnet_link')]


def _driver(path, section='arm_driver') -> dict:
    with open(path, encoding='utf-8') as fh:
        return yaml.safe_load(fh)[section]['ros__parameters']


def _rotation(rpy) -> np.ndarray:
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _about(axis, angle: float) -> np.ndarray:
    """Rotation by `angle` about the unit `axis` (Rodrigues)."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * cross + (1 - math.cos(angle)) * cross @ cross


def _transform(rotation: np.ndarray, translation=(0.0, 0.0, 0.0)) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = translation
    return t


ORIGIN = Pose2D(0.0, 0.0, 0.0)


def link_poses(robot: URDF, positions: dict[str, float],
               base: Pose2D = ORIGIN) -> dict[str, np.ndarray]:
    """Every link's pose (4x4) with base_link at the planar pose `base`: the joints' origins
    composed down the tree, each movable joint turned by its position about its axis."""
    poses = {robot.get_root(): _transform(_rotation((0.0, 0.0, base.yaw_rad)),
                                          (base.x_m, base.y_m, 0.0))}
    pending = list(robot.joints)
    while pending:
        joint = next(j for j in pending if j.parent in poses)
        pending.remove(joint)
        origin = _transform(_rotation(joint.origin.rpy), joint.origin.xyz)
        motion = np.eye(4)
        if joint.type != 'fixed':
            motion = _transform(_about(joint.axis, positions.get(joint.name, 0.0)))
        poses[joint.child] = poses[joint.parent] @ origin @ motion
    return poses


def _at(poses: dict[str, np.ndarray], link: str) -> np.ndarray:
    return poses[link][:3, 3]


def test_the_chain_runs_base_pr90_arm_pw70_hand_magnet():
    assert [(j.name, j.type, j.parent, j.child) for j in ROBOT.joints] == CHAIN
    assert ROBOT.get_root() == 'base_link'
    for link in ROBOT.links:
        assert link.collisions and link.visuals, link.name


@pytest.mark.parametrize('params', ['hardware.yaml', 'sim.yaml'])
def test_joints_are_the_drivers_with_its_soft_limits(params):
    path = config_file(params)
    driver = _driver(path)
    robot = URDF.from_xml_string(robot_description(driver_params=path))
    movable = [j for j in robot.joints if j.type != 'fixed']
    assert [j.name for j in movable] == list(ARM_JOINTS)
    assert set(ARM_JOINTS) == set(driver['joint_names'])
    axes = {'base_yaw_joint': [0, 0, -1], 'wrist_yaw_joint': [0, 0, -1],
            'wrist_pitch_joint': [0, 1, 0]}
    for joint in movable:
        i = driver['joint_names'].index(joint.name)
        assert joint.type == 'revolute'
        assert list(joint.axis) == axes[joint.name]
        assert (joint.limit.lower, joint.limit.upper) == (driver['min_pos_rad'][i],
                                                          driver['max_pos_rad'][i])
        assert joint.limit.velocity == driver['max_vel_radps'][i]


def test_the_behaviour_commands_the_urdfs_joints():
    movable = {j.name for j in ROBOT.joints if j.type != 'fixed'}
    assert set(paper_to_joints(0.1, 0.2)) | {'wrist_pitch_joint'} == movable


def test_lengths_and_mount_are_robot_yamls():
    joints = {j.name: j for j in ROBOT.joints}
    g = GEOMETRY
    assert joints['arm_mount_joint'].origin.xyz == pytest.approx(
        [g.mount_x_m, g.mount_y_m, g.mount_z_m])
    assert joints['base_yaw_joint'].origin.xyz == pytest.approx(
        [0, 0, g.grasp_height_m - g.mount_z_m])
    assert joints['wrist_yaw_joint'].origin.xyz == pytest.approx([-g.arm_length_m, 0, 0])
    assert joints['wrist_pitch_joint'].origin.xyz == pytest.approx([0, 0, 0])
    assert joints['magnet_joint'].origin.xyz == pytest.approx([-g.hand_length_m, 0, 0])
    base_box = ROBOT.link_map['base_link'].collisions[0].geometry
    assert base_box.size == pytest.approx(
        [g.footprint_length_m, g.footprint_width_m, g.height_m])
    poses = link_poses(ROBOT, {})
    assert _at(poses, 'magnet_link') == pytest.approx(
        [g.mount_x_m - g.arm_length_m - g.hand_length_m, g.mount_y_m, g.grasp_height_m])


def _write_params(path, section: str, params: dict) -> str:
    path.write_text(yaml.safe_dump({section: {'ros__parameters': params}}))
    return str(path)


def test_the_urdf_follows_an_edited_robot_yaml_and_driver_section(tmp_path):
    params = read_ros_parameters(config_file('robot.yaml'))
    params['arm'].update(arm_length_m=0.5, hand_length_m=0.2, mount_x_m=-0.3, mount_y_m=0.1,
                         mount_z_m=0.6, grasp_height_m=0.95)
    robot_yaml = _write_params(tmp_path / 'robot.yaml', '/**', params)
    driver = _driver(config_file('hardware.yaml'))
    order = [2, 0, 1]   # another order of joint_names: the limits follow the names
    for key in ('joint_names', 'min_pos_rad', 'max_pos_rad', 'max_vel_radps'):
        driver[key] = [driver[key][i] for i in order]
    driver['min_pos_rad'] = [-1.0, -1.5, -2.5]
    driver['max_pos_rad'] = [1.0, 1.5, 2.5]
    driver_yaml = _write_params(tmp_path / 'driver.yaml', 'my_arm', driver)
    robot = URDF.from_xml_string(
        robot_description(robot_yaml, driver_yaml, driver_section='my_arm'))
    joints = {j.name: j for j in robot.joints}
    assert joints['arm_mount_joint'].origin.xyz == pytest.approx([-0.3, 0.1, 0.6])
    assert joints['base_yaw_joint'].origin.xyz == pytest.approx([0, 0, 0.35])
    assert joints['wrist_yaw_joint'].origin.xyz == pytest.approx([-0.5, 0, 0])
    assert joints['magnet_joint'].origin.xyz == pytest.approx([-0.2, 0, 0])
    for i, name in enumerate(driver['joint_names']):
        assert (joints[name].limit.lower, joints[name].limit.upper) == (
            driver['min_pos_rad'][i], driver['max_pos_rad'][i])


def test_a_geometry_in_memory_gives_the_urdf_of_its_robot_yaml(tmp_path):
    assert robot_description_of(GEOMETRY) == TEXT
    edited = dataclasses.replace(GEOMETRY, arm_length_m=0.5)
    joints = {j.name: j for j in URDF.from_xml_string(robot_description_of(edited)).joints}
    assert joints['wrist_yaw_joint'].origin.xyz == pytest.approx([-0.5, 0, 0])


def test_the_arm_chain_folds_the_fixed_joints_into_the_movable_ones():
    g = GEOMETRY
    assert arm_chain(TEXT) == ArmChain(
        joints=(ArmJoint('base_yaw_joint', pytest.approx((g.mount_x_m, g.mount_y_m,
                                                          g.grasp_height_m)), (0, 0, -1)),
                ArmJoint('wrist_yaw_joint', (-g.arm_length_m, 0, 0), (0, 0, -1)),
                ArmJoint('wrist_pitch_joint', (0, 0, 0), (0, 1, 0))),
        magnet_m=(-g.hand_length_m, 0, 0))


@pytest.mark.parametrize('edit,error', [
    (('<origin rpy="0 0 0" xyz="-0.43 0 0"/>', '<origin rpy="0 0 0.1" xyz="-0.43 0 0"/>'),
     'wrist_yaw_joint: a rotated origin'),
    (('<child link="magnet_link"/>', '<child link="tool_link"/>'),
     'ends at tool_link, not at magnet_link'),
    (('</robot>', '<joint name="x" type="fixed"><parent link="arm_link"/>'
                  '<child link="y"/></joint></robot>'), 'branches at arm_link'),
])
def test_an_arm_chain_that_is_not_one_is_refused(edit, error):
    assert edit[0] in TEXT
    with pytest.raises(ValueError, match=error):
        arm_chain(TEXT.replace(*edit))


def test_the_xacros_defaults_are_the_installed_robot_yaml_and_hardware_yaml():
    import xacro

    assert xacro.process_file(str(xacro_file())).toprettyxml(indent='  ') == TEXT


# ---- against the kinematics -----------------------------------------------------------------

def _plate(profile, opening_rad: float) -> np.ndarray:
    """The magnet's spot on the handle in the door frame: knob k out of the leaf at radius d,
    mirrored in X for a left hinge."""
    d, k = profile.radius_m, profile.knob_m
    x = d * math.cos(opening_rad) - k * math.sin(opening_rad)
    y = d * math.sin(opening_rad) + k * math.cos(opening_rad)
    return np.array([-x if profile.hinge_side == 'left' else x, y])


def test_the_urdf_chain_is_the_kinematics_chain():
    """DoorModel.forward gives the platform pose for door, wrist and arm angles; base_link put
    there with the arm at (theta3, theta4) holds the magnet on the handle, the theta3 axis on
    DoorModel.wrist and the theta4 axis on the platform point."""
    robot = load_robot()
    human = load_object('human')
    model = model_for(human, robot.arm)
    rng = np.random.default_rng(7)
    for theta1, theta3, theta4 in rng.uniform([0.0, -2.0, -2.0], [1.5, 2.0, 2.0], (50, 3)):
        platform = model.forward(theta1, theta3, theta4)
        base = Pose2D(*robot.base_pose(*platform))
        poses = link_poses(ROBOT, paper_to_joints(theta3, theta4), base)
        assert _at(poses, 'magnet_link') == pytest.approx(
            [*_plate(human, theta1), GEOMETRY.grasp_height_m], abs=1e-9)
        assert _at(poses, 'wrist_link')[:2] == pytest.approx(model.wrist(theta1), abs=1e-9)
        assert _at(poses, 'arm_link')[:2] == pytest.approx(platform[:2], abs=1e-9)


@pytest.mark.parametrize('door', ['human', 'human_left'])
def test_the_arm_targets_door_opener_commands_put_the_magnet_on_the_plate(door):
    """plan_trial's arm_targets_at (position_arm re-aims the arm from where the approach left the
    base) and its estimate (the door angle from odometry, with the joint angles it implies)."""
    profile = load_object(door)
    door_in_odom = Pose2D(1.0, -1.5, 0.3)
    sign = -1.0 if profile.hinge_side == 'left' else 1.0
    plan = plan_trial(profile, load_robot(), door_in_odom, sign * math.radians(30),
                      sign * math.radians(30), speed_mps=0.5, accel_mps2=0.7)
    height = GEOMETRY.grasp_height_m

    def magnet_in_odom(base: Pose2D, joints: dict[str, float]) -> np.ndarray:
        return _at(link_poses(ROBOT, joints, base), 'magnet_link')

    def in_odom(door_xy) -> list[float]:
        p = door_in_odom.compose(Pose2D(door_xy[0], door_xy[1], 0.0))
        return [p.x_m, p.y_m, height]

    for dx, dy, dyaw in ((0.0, 0.0, 0.0), (0.005, -0.01, 0.02), (-0.01, 0.005, -0.03)):
        base = plan.grasp_pose.compose(Pose2D(dx, dy, dyaw))
        joints = plan.arm_targets_at(base)
        assert joints is not None
        assert magnet_in_odom(base, joints) == pytest.approx(in_odom(_plate(profile, 0.0)),
                                                             abs=1e-6)
    for travel_m in (0.05, 0.2, 0.4):
        motion = Pose2D(travel_m, 0.0, 0.0)
        estimate = plan.estimate(motion)
        assert estimate is not None and estimate.opening > 0.0
        base = plan.grasp_pose.compose(motion)
        assert magnet_in_odom(base, estimate.joints) == pytest.approx(
            in_odom(_plate(profile, estimate.opening)), abs=1e-6)


def _matrix(quaternion) -> np.ndarray:
    x, y, z, w = quaternion
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_the_urdfs_joints_as_transforms_agree_with_urdf_parser_py():
    """What a replay broadcasts on /tf (joint_transform per joint) and the forward kinematics
    over them (link_positions) are the URDF's, read independently by urdf_parser_py."""
    joints = urdf_joints(TEXT)
    assert [(j.name, j.kind, j.parent, j.child) for j in joints] == CHAIN
    rng = np.random.default_rng(11)
    for q in rng.uniform(-2.0, 2.0, (20, 3)):
        positions = dict(zip(ARM_JOINTS, q))
        poses = link_poses(ROBOT, positions)
        found = link_positions(joints, positions)
        for link in ('arm_mount_link', 'arm_link', 'wrist_link', 'hand_link', 'magnet_link'):
            assert found[link] == pytest.approx(_at(poses, link), abs=1e-9), link
        for joint in joints:
            xyz, quaternion = joint_transform(joint, positions.get(joint.name, 0.0))
            expected = np.linalg.inv(poses[joint.parent]) @ poses[joint.child]
            assert xyz == pytest.approx(expected[:3, 3], abs=1e-9)
            assert _matrix(quaternion) == pytest.approx(expected[:3, :3], abs=1e-9)


# ---- MuJoCo ---------------------------------------------------------------------------------

def test_mujoco_compiles_the_urdf_and_agrees_on_the_chain():
    model = mujoco.MjModel.from_xml_string(TEXT)
    data = mujoco.MjData(model)
    driver = _driver(config_file('hardware.yaml'))
    names = [model.joint(i).name for i in range(model.njnt)]
    assert names == list(ARM_JOINTS)
    for i, name in enumerate(names):
        j = driver['joint_names'].index(name)
        assert model.jnt_limited[i]
        assert list(model.jnt_range[i]) == [driver['min_pos_rad'][j], driver['max_pos_rad'][j]]
    rng = np.random.default_rng(3)
    for q in rng.uniform(-1.5, 1.5, (20, 3)):
        positions = dict(zip(ARM_JOINTS, q))
        data.qpos[:] = [positions[n] for n in names]
        mujoco.mj_kinematics(model, data)
        poses = link_poses(ROBOT, positions)
        for link in ('arm_link', 'wrist_link', 'hand_link'):
            assert data.body(link).xpos == pytest.approx(_at(poses, link), abs=1e-9)
            assert data.body(link).xmat.reshape(3, 3) == pytest.approx(
                poses[link][:3, :3], abs=1e-9)


# ---- errors and the console script ----------------------------------------------------------

def test_a_missing_file_is_named(tmp_path):
    missing = tmp_path / 'nope.yaml'
    with pytest.raises(FileNotFoundError, match='nope.yaml'):
        robot_description(robot_yaml=missing)
    with pytest.raises(FileNotFoundError, match='nope.yaml'):
        robot_description(driver_params=missing)


def test_a_missing_field_or_section_names_the_file_and_the_key(tmp_path):
    params = read_ros_parameters(config_file('robot.yaml'))
    del params['arm']['hand_length_m']
    robot_yaml = _write_params(tmp_path / 'robot.yaml', '/**', params)
    with pytest.raises(ValueError, match=r'robot\.yaml: arm\.hand_length_m is required'):
        robot_description(robot_yaml=robot_yaml)
    with pytest.raises(ValueError, match=r'hardware\.yaml: no arm_pilot section'):
        robot_description(driver_section='arm_pilot')
    driver = _driver(config_file('hardware.yaml'))
    driver['joint_names'] = ['base_yaw_joint', 'wrist_yaw_joint', 'wrist_tilt_joint']
    driver_yaml = _write_params(tmp_path / 'driver.yaml', 'arm_driver', driver)
    with pytest.raises(ValueError, match=r'driver\.yaml: arm_driver\.joint_names has no '
                                         r'wrist_pitch_joint'):
        robot_description(driver_params=driver_yaml)
    driver = _driver(config_file('hardware.yaml'))
    driver['max_pos_rad'] = driver['max_pos_rad'][:2]
    driver_yaml = _write_params(tmp_path / 'driver.yaml', 'arm_driver', driver)
    with pytest.raises(ValueError, match=r'driver\.yaml: arm_driver\.max_pos_rad must be one'):
        robot_description(driver_params=driver_yaml)


def _console_script() -> str:
    return str(package_share_dir(PACKAGE).parents[1] / 'lib' / PACKAGE / 'robot_description')


def test_the_console_script_prints_the_urdf(tmp_path):
    done = subprocess.run([_console_script()], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout == TEXT
    out = tmp_path / 'atrv.urdf'
    done = subprocess.run([_console_script(), '--driver-params', str(config_file('sim.yaml')),
                           '-o', str(out)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert out.read_text() == robot_description(driver_params=config_file('sim.yaml'))


def test_the_console_script_names_a_missing_file(tmp_path):
    missing = tmp_path / 'nope.yaml'
    done = subprocess.run([_console_script(), '--robot-yaml', str(missing)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert str(missing) in done.stderr and not done.stdout
