"""The parameter specs accept both config files and name a bad parameter."""

from pathlib import Path

import pytest
import yaml

from atrv_base_bridge.params import SPECS, controller_config
from atrv_common.params import ParameterError, validate

CONFIG = Path(__file__).resolve().parents[3] / 'config'


@pytest.mark.parametrize('name', ['hardware.yaml', 'sim.yaml'])
def test_config_sections_validate(name):
    section = yaml.safe_load((CONFIG / name).read_text())['base_bridge']['ros__parameters']
    values = validate(SPECS, section)
    config = controller_config(values)
    assert config.resend_period_s <= 0.1  # >= 10 Hz
    assert set(section) == {s.name for s in SPECS}, 'every parameter is spelled out'


@pytest.mark.parametrize('name,value', [('max_speed_mps', -1.0), ('resend_period_s', 0.5),
                                        ('port', 3), ('baudrate', 1234), ('max_sped_mps', 1.0)])
def test_bad_parameter_is_named(name, value):
    with pytest.raises(ParameterError) as info:
        validate(SPECS, {name: value})
    assert info.value.name == name
    assert name in str(info.value)


def test_every_spec_has_a_description_and_numeric_range():
    for spec in SPECS:
        assert spec.description
        if spec.type in ('int', 'double'):
            assert spec.min is not None or spec.choices, spec.name


@pytest.mark.parametrize('name,value', [('e_stop_decel_mps2', 0.5),
                                        ('e_stop_turn_decel_radps2', 2.0),
                                        ('e_stop_brake_timeout_s', 0.2)])
def test_stop_limits_that_do_not_fit_the_drive_limits_are_named(name, value):
    values = validate(SPECS, {'max_accel_mps2': 0.7, 'max_turn_accel_radps2': 2.6,
                              'max_speed_mps': 0.5, name: value})
    with pytest.raises(ParameterError) as info:
        controller_config(values)
    assert info.value.name == name
