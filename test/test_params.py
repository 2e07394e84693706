"""Parameter loading: the shipped files load, and every kind of bad value raises ConfigError
naming the file, the key, the value and what was expected."""
from __future__ import annotations

import copy

import pytest
import yaml

from aphi_base.config_reader import load_ros_parameters, unflatten, flatten
from aphi_base.errors import ConfigError
from aphi_base.params import load_robot, load_sensors, load_world

from conftest import CONFIG


def _write_robot(tmp_path, mutate):
    doc = yaml.safe_load((CONFIG / "robot.yaml").read_text())
    doc = copy.deepcopy(doc)
    mutate(doc["/**"]["ros__parameters"]["robot"])
    path = tmp_path / "robot_bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_shipped_files_load(robot, sensors, world):
    assert robot.mass_kg == pytest.approx(3.061)
    assert robot.rotors.thrust_to_drag_m == pytest.approx(0.0187)
    assert robot.rotors.drag_coefficient == pytest.approx(2.338e-5)
    assert robot.rotors.speed_min_hz == pytest.approx(16.0)
    assert robot.rotors.speed_max_hz == pytest.approx(101.98, abs=0.01)
    assert sensors.mocap.rate_hz == 100.0 and sensors.imu.rate_hz == 1000.0
    assert sensors.imu.accel_noise_mps2 == 0.05 and sensors.ft.force_noise_n == 0.05
    assert world.wall.name == "low" and world.wall.friction == pytest.approx(0.1)
    assert world.with_wall("high").wall.friction == pytest.approx(1.0)
    assert world.contact.solref == (0.005, 1.0)


def test_dataclasses_are_frozen(robot):
    with pytest.raises(AttributeError):
        robot.mass_kg = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    "mutate, key, expected",
    [
        (lambda r: r.pop("mass"), "robot.mass", "present"),
        (lambda r: r.__setitem__("mass", "heavy"), "robot.mass", "a number"),
        (lambda r: r.__setitem__("mass", 0.0), "robot.mass", "> 0"),
        (lambda r: r.__setitem__("mass", -3.0), "robot.mass", "> 0"),
        (lambda r: r.__setitem__("inertia", [0.1, 0, 0, 0, -0.1, 0, 0, 0, 0.2]), "robot.inertia", "positive definite"),
        (lambda r: r.__setitem__("inertia", [0.1, 0.5, 0, 0, 0.1, 0, 0, 0, 0.2]), "robot.inertia", "symmetric"),
        (lambda r: r.__setitem__("inertia", [0.1, 0.1, 0.2]), "robot.inertia", "exactly 9"),
        (lambda r: r["rotors"].__setitem__("thrust_max", 0.2), "robot.rotors.thrust_max", "reversed"),
        (lambda r: r["rotors"].__setitem__("thrust_min", -0.5), "robot.rotors.thrust_min", ">= 0"),
        (lambda r: r["rotors"].__setitem__("tilt_signs", [1, -1, 1]), "robot.rotors.tilt_signs", "exactly 6"),
        (lambda r: r["rotors"].__setitem__("spin_signs", [1, -1, 1, -1, 1, 2]), "robot.rotors.spin_signs[5]", "one of [-1, 1]"),
        (lambda r: r["end_effector"].__setitem__("offset", [0.0, 0.7]), "robot.end_effector.offset", "exactly 3"),
        (lambda r: r["rotors"].__setitem__("count", 6.5), "robot.rotors.count", "an integer"),
        (lambda r: r["rotor_rate"].__setitem__("speed_ref", float("nan")), "robot.rotor_rate.speed_ref", "finite"),
        (lambda r: r.pop("esc"), "robot.esc", "present"),
    ],
)
def test_bad_robot_values_raise_config_error(tmp_path, mutate, key, expected):
    path = _write_robot(tmp_path, mutate)
    with pytest.raises(ConfigError) as err:
        load_robot(path)
    msg = str(err.value)
    assert str(path) in msg, msg
    assert f"'{key}'" in msg, msg
    assert expected in msg, msg
    assert err.value.key == key
    assert isinstance(err.value, ValueError)


def test_unknown_wall_is_rejected(tmp_path):
    doc = yaml.safe_load((CONFIG / "world.yaml").read_text())
    doc["/**"]["ros__parameters"]["world"]["wall"] = "glass"
    path = tmp_path / "world.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match=r"world\.wall.*'glass'.*world\.surfaces \[.*'high'.*'low'"):
        load_world(path)
    with pytest.raises(ConfigError, match="glass"):
        load_world(CONFIG / "world.yaml", wall="glass")


def test_sensor_noise_must_be_nonnegative(tmp_path):
    doc = yaml.safe_load((CONFIG / "sensors.yaml").read_text())
    doc["/**"]["ros__parameters"]["sensors"]["imu"]["gyro_noise"] = -1.0
    path = tmp_path / "sensors.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match=r"sensors\.imu\.gyro_noise"):
        load_sensors(path)


def test_file_level_errors(tmp_path):
    with pytest.raises(ConfigError, match="an existing YAML file"):
        load_robot(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: [unclosed")
    with pytest.raises(ConfigError, match="valid YAML"):
        load_robot(bad)
    no_params = tmp_path / "nop.yaml"
    no_params.write_text(yaml.safe_dump({"/**": {"parameters": {}}}))
    with pytest.raises(ConfigError, match="ros__parameters"):
        load_ros_parameters(no_params)


def test_flatten_roundtrip():
    nested = {"robot": {"mass": 3.0, "rotors": {"count": 6}}}
    flat = flatten(nested)
    assert flat == {"robot.mass": 3.0, "robot.rotors.count": 6}
    assert unflatten(flat) == nested


def test_an_exponent_without_a_dot_is_a_number_in_files_and_in_p(tmp_path):
    """``1e-9`` is a number (YAML 1.2, ROS 2's parameter parser), not YAML 1.1's string: in a
    parameter file and in ``-p``; what is not a number stays a string."""
    from aphi import overrides
    from aphi_base.config_reader import load_ros_parameters, safe_load

    assert overrides.parse(["nmpc.qp_tol:=1e-9"]) == {"nmpc.qp_tol": 1e-9}
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    nmpc:\n      qp_tol: 1e-9\n      tags: [2E+3, -1e0, 1e, e5, 1.5]\n")
    assert load_ros_parameters(f) == {"nmpc": {"qp_tol": 1e-9, "tags": [2000.0, -1.0, "1e", "e5", 1.5]}}
    assert safe_load("0x1f") == 31 and safe_load("north") == "north"
