"""The held contact force of the predictive admittance (nmpc.admittance_contact_force: held)."""
import numpy as np
import pytest

from aphi_base.allocation import hover_thrusts, wrench_map
from aphi_base.rotation import euler_to_matrix, quat_to_matrix
from aphi_control.core import held_force as hf
from aphi_control.core.quaternion import quat_from_euler


def test_the_body_normal_matches_the_rotation_matrices(rng):
    for _ in range(20):
        eta = rng.uniform(-3.0, 3.0, 3) * np.array([0.5, 0.4, 1.0])
        v = rng.normal(size=3)
        np.testing.assert_allclose(hf._euler_matrix_row_dot(eta, v), euler_to_matrix(eta).T @ v, atol=1e-12)
        q = quat_from_euler(eta)
        np.testing.assert_allclose(hf._quat_matrix_row_dot(q, v), quat_to_matrix(q).T @ v, atol=1e-12)


@pytest.mark.parametrize("quaternion", [False, True])
def test_the_normal_push_is_limited_to_what_thrust_and_gravity_push(robot, quaternion):
    """At rest against the face the measured force passes; a collision's excess over the actuators'
    push is cut; no push measured, or a tangential force: unchanged; an inclined face adds gravity."""
    R_S = np.eye(3)
    held = hf.HeldForce(robot, R_S, quaternion)
    G = wrench_map(robot)
    gamma = hover_thrusts(robot) + np.linalg.pinv(G) @ np.array([0.0, 4.0, 0.0, 0.0, 0.0, 0.0])  # 4 N into +y
    att = quat_from_euler(np.zeros(3)) if quaternion else np.zeros(3)
    assert held.push_n(att, gamma) == pytest.approx(4.0, abs=1e-9)
    np.testing.assert_allclose(held([0.3, -3.9, 0.1], att, gamma), [0.3, -3.9, 0.1])  # at rest: measured
    np.testing.assert_allclose(held([0.3, -17.6, 0.1], att, gamma), [0.3, -4.0, 0.1])  # the collision's excess
    np.testing.assert_allclose(held([0.0, -5.0, 0.0], att, hover_thrusts(robot)), [0.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(held([0.2, 0.05, 0.0], att, gamma), [0.2, 0.05, 0.0])  # no push: unchanged
    c, s = np.cos(np.radians(15.0)), np.sin(np.radians(15.0))  # the face looks down (incline_m15): y_S up by 15 deg
    R_inc = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    inc = hf.HeldForce(robot, R_inc, quaternion)
    assert inc.push_n(att, hover_thrusts(robot)) == pytest.approx(0.0, abs=1e-9)  # hover thrust balances gravity


def test_the_modes_are_the_schema_choices_and_the_admittance_default_is_held():
    from aphi_base.schema import load_schema
    from aphi_control.core.nmpc_config import load_nmpc

    assert load_schema()["nmpc.admittance_contact_force"].one_of == hf.MODES
    from aphi_control.core.predictive_options import options_summary

    assert load_nmpc(controller="admittance").admittance_contact_force == "held"
    assert options_summary(load_nmpc(controller="admittance"))["admittance_contact_force"] == "held"
    assert "admittance_contact_force" not in options_summary(load_nmpc(controller="hybrid"))
