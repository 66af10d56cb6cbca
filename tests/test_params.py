"""Platform parameters: Table I values, provenance, validation with field names."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from uamkit.errors import ParameterError
from uamkit.models.params import RigidBody, default_params, load_params


def test_table_one_totals():
    """The shipped parameters give the paper's 1.21 kg and 16 x 2.6 N of thrust."""
    p = default_params()
    assert p.total_mass_kg == pytest.approx(1.21, abs=0.005)
    assert p.max_total_thrust_n == pytest.approx(41.6)
    assert p.generator.arm_length_m == 0.21
    assert p.frame.body.mass_kg == 0.168 and p.generator.body.mass_kg == 0.222
    assert [j.link.mass_kg for j in p.arm.joints] == [0.044, 0.040, 0.043]


def test_every_number_has_provenance():
    """Each top-level numeric group of the parameter file says where it came from."""
    p = default_params()
    for key in (
        "frame.body.mass_kg",
        "generator.arm_length_m",
        "generator.rotor_thrust_max_n",
        "arm.mount_m",
        "remainder.mass_kg",
        "arm.gripper.opening_min_m",
    ):
        assert p.provenance.get(key)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mass_kg": -0.1, "inertia_diag_kgm2": (1e-4, 1e-4, 1e-4)}, "mass_kg"),
        ({"mass_kg": 0.1, "inertia_diag_kgm2": (1e-4, -1e-4, 1e-4)}, "inertia_diag_kgm2"),
        ({"mass_kg": 0.1, "inertia_diag_kgm2": (1e-4, 1e-4, 5e-4)}, "inertia_diag_kgm2"),
    ],
)
def test_rigid_body_refuses_unphysical_values(kwargs, field):
    """Negative mass and non-positive-definite / inconsistent inertia are refused by name."""
    with pytest.raises(ParameterError) as info:
        RigidBody(**kwargs)
    assert info.value.field == field
    assert field in str(info.value)


def test_gimbal_range_outside_bounds_is_refused():
    """A gimbal range beyond pi (or not positive) names the field and the value."""
    g = default_params().generator
    for bad in (0.0, -1.0, 4.0):
        with pytest.raises(ParameterError, match="gimbal_range_rad") as info:
            dataclasses.replace(g, gimbal_range_rad=bad)
        assert repr(bad) in str(info.value)


def _edited_file(tmp_path: Path, old: str, new: str) -> Path:
    from uamkit.assets import asset_path

    text = asset_path("uam", "platform.toml").read_text()
    assert old in text
    path = tmp_path / "params.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_file_errors_name_the_dotted_field_and_file(tmp_path):
    """A bad value in a parameter file is reported with its dotted path and the file."""
    path = _edited_file(tmp_path, "mass_kg = 0.168", "mass_kg = -0.168")
    with pytest.raises(ParameterError) as info:
        load_params(path)
    assert info.value.field == "frame.body.mass_kg"
    assert str(path) in str(info.value)

    path = _edited_file(tmp_path, "gimbal_range_rad = 3.141592653589793", "gimbal_range_rad = 7.0")
    with pytest.raises(ParameterError, match=r"generator\.gimbal_range_rad.*7\.0"):
        load_params(path)


def test_file_errors_for_types_and_unknown_keys(tmp_path):
    """Wrong types and unknown keys are refused with the accepted keys listed."""
    path = _edited_file(tmp_path, "rotor_count = 4", 'rotor_count = "four"')
    with pytest.raises(ParameterError, match=r"generator\.rotor_count.*an integer"):
        load_params(path)
    path = _edited_file(tmp_path, "rotor_count = 4", "rotor_count = 4\nrotor_colour = 1")
    with pytest.raises(ParameterError, match=r"generator\.rotor_colour.*one of the keys"):
        load_params(path)
    path = _edited_file(tmp_path, "rotor_count = 4", "rotor_count = ")
    with pytest.raises(ParameterError, match="valid TOML"):
        load_params(path)


def test_arm_joint_limits_must_be_ordered():
    """An arm joint with lower >= upper is refused."""
    j = default_params().arm.joints[0]
    with pytest.raises(ParameterError, match="upper_rad"):
        dataclasses.replace(j, lower_rad=1.0, upper_rad=0.5)
    with pytest.raises(ParameterError, match="axis"):
        dataclasses.replace(j, axis=(0.0, 2.0, 0.0))
    assert math.isclose(j.upper_rad, 1.57)
