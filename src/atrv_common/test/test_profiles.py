"""The one reader of robot.yaml and doors.yaml: the installed files load whole, a bad field is
named in the error."""

import dataclasses
import math

import pytest
import yaml

from atrv_common.config_files import config_file
from atrv_common.profiles import (
    DOOR,
    DRAWER,
    load_object,
    load_objects,
    load_robot_geometry,
    robot_parameters,
)


def test_every_profile_of_the_installed_doors_yaml_loads_with_all_its_fields():
    objects = load_objects()
    params = yaml.safe_load(config_file('doors.yaml').read_text())['/**']['ros__parameters']
    assert list(objects) == params['object_names']
    for name, profile in objects.items():
        given = params[name]
        assert profile.name == name and profile.kind in (DOOR, DRAWER)
        for key, value in given.items():
            assert getattr(profile, key) == value, (name, key)
        other = ('travel_m', 'front_width_m') if profile.kind == DOOR else ('radius_m',)
        assert all(getattr(profile, key) is None for key in other), name


def test_robot_yaml_loads_every_field():
    robot = load_robot_geometry()
    params = yaml.safe_load(config_file('robot.yaml').read_text())['/**']['ros__parameters']
    for group in ('arm', 'base'):
        for key, value in params[group].items():
            assert getattr(robot, key) == value, key


def test_robot_parameters_write_a_robot_yaml_that_loads_back(tmp_path):
    robot = load_robot_geometry()
    params = yaml.safe_load(config_file('robot.yaml').read_text())['/**']['ros__parameters']
    assert robot_parameters(robot) == params
    edited = dataclasses.replace(robot, arm_length_m=0.5, footprint_width_m=0.7)
    path = tmp_path / 'robot.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': robot_parameters(edited)}}))
    assert load_robot_geometry(path) == edited


def _doors(tmp_path, **profile):
    path = tmp_path / 'doors.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'object_names': ['x'], 'x': profile}}}))
    return path


def _human(**changes):
    values = yaml.safe_load(config_file('doors.yaml').read_text())['/**']['ros__parameters']
    return {**values['human'], **changes}


@pytest.mark.parametrize('changes,field', [
    ({'radius_m': -1.0}, 'x.radius_m'),
    ({'kind': 'window'}, 'x.kind'),
    ({'knob_m': math.nan}, 'x.knob_m'),
    ({'hinge_side': 'top'}, 'x.hinge_side'),
    ({'success_criterion': 'travel_fraction'}, 'x.success_criterion'),
    ({'travel_m': 0.5}, 'x.travel_m'),                     # a drawer field on a door
    ({'leaf_width_m': 0.5}, 'x.leaf_width_m'),             # narrower than the radius
    ({'radius_m': 0.5}, 'x.success_criterion'),            # eq. 9 cannot give 0.66 m
    ({'stop_angle_rad': 4.0}, 'x.stop_angle_rad'),
    ({'mass_kg': True}, 'x.mass_kg'),
    ({'course_correction': 'yes'}, 'x.course_correction'),
    ({'course_correction': 1}, 'x.course_correction'),
])
def test_a_bad_field_is_named(tmp_path, changes, field):
    with pytest.raises(ValueError, match=field.replace('.', r'\.')):
        load_objects(_doors(tmp_path, **_human(**changes)))


def test_a_missing_field_is_named(tmp_path):
    values = _human()
    del values['handle_height_m']
    with pytest.raises(ValueError, match=r'x\.handle_height_m is required'):
        load_objects(_doors(tmp_path, **values))


def test_course_correction_is_each_objects_own_and_never_on_for_a_drawer(tmp_path):
    objects = load_objects()
    assert objects['human'].course_correction and objects['human_left'].course_correction
    assert not objects['drawer'].course_correction
    values = yaml.safe_load(config_file('doors.yaml').read_text())['/**']['ros__parameters']
    with pytest.raises(ValueError, match=r'x\.course_correction must be false for a drawer'):
        load_objects(_doors(tmp_path, **{**values['drawer'], 'course_correction': True}))
    without = _human()
    del without['course_correction']
    with pytest.raises(ValueError, match=r'x\.course_correction is required'):
        load_objects(_doors(tmp_path, **without))


def test_not_a_params_file_and_an_unknown_name(tmp_path):
    bad = tmp_path / 'doors.yaml'
    bad.write_text('just: text\n')
    with pytest.raises(ValueError, match='ros__parameters'):
        load_objects(bad)
    with pytest.raises(ValueError, match='no object profile .garage. .known: cabinet'):
        load_object('garage')


def test_a_robot_field_left_out_is_named(tmp_path):
    params = yaml.safe_load(config_file('robot.yaml').read_text())
    del params['/**']['ros__parameters']['arm']['hand_length_m']
    path = tmp_path / 'robot.yaml'
    path.write_text(yaml.safe_dump(params))
    with pytest.raises(ValueError, match=r'arm\.hand_length_m is required'):
        load_robot_geometry(path)
