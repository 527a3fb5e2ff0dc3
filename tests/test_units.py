"""Rotor-speed units and rotations (``hphjax.vehicle.units``, ``hphjax.model.rotations``)
against hand-computed values, on numpy and jax inputs."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from hphjax.model import rotations as R
from hphjax.vehicle import units

jax.config.update("jax_enable_x64", True)


def test_rpm_and_rad_s_by_hand():
    # 60 RPM is one revolution per second: 2 pi rad/s; 30 RPM is pi rad/s
    assert units.rpm_to_rad_s(60.0) == pytest.approx(6.283185307179586, rel=1e-15)
    assert units.rpm_to_rad_s(30.0) == pytest.approx(3.141592653589793, rel=1e-15)
    assert units.rad_s_to_rpm(1.0) == pytest.approx(9.549296585513721, rel=1e-15)  # 30/pi
    assert units.RAD_S_PER_RPM == pytest.approx(0.10471975511965977, rel=1e-15)
    # Gamera's 20 RPM: 2 pi / 3 rad/s
    np.testing.assert_allclose(units.rpm_to_rad_s(np.array([20.0, 0.0, -20.0])),
                               [2.0943951023931953, 0.0, -2.0943951023931953], rtol=1e-15)
    om = units.rpm_to_rad_s(jnp.asarray([20.0, 90.0], jnp.float64))
    assert isinstance(om, jax.Array) and om.dtype == jnp.float64
    np.testing.assert_allclose(om, [2 * math.pi / 3, 3 * math.pi], rtol=1e-15)
    np.testing.assert_allclose(jax.jit(units.rad_s_to_rpm)(om), [20.0, 90.0], rtol=1e-15)
    assert jax.grad(units.rpm_to_rad_s)(1.0) == pytest.approx(math.pi / 30, rel=1e-15)


def test_rpm_conversion_is_the_2pi_over_60_float_bit_for_bit():
    """Every caller gets the float it got from rpm * 2 pi / 60 and omega * 60 / (2 pi)."""
    x = np.random.default_rng(0).uniform(0.0, 2000.0, 10000)
    np.testing.assert_array_equal(units.rpm_to_rad_s(x), x * 2.0 * math.pi / 60.0)
    np.testing.assert_array_equal(units.rad_s_to_rpm(x), x * 60.0 / (2.0 * math.pi))


S = math.sqrt(0.5)
# (roll, pitch, yaw) rad -> quaternion (w, x, y, z), by hand: half-angle rotations about one axis
EULER_QUAT = [((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)),
              ((math.pi / 2, 0.0, 0.0), (S, S, 0.0, 0.0)),
              ((0.0, math.pi / 2, 0.0), (S, 0.0, S, 0.0)),
              ((0.0, 0.0, math.pi / 2), (S, 0.0, 0.0, S)),
              ((0.0, 0.0, math.pi), (0.0, 0.0, 0.0, 1.0)),
              # yaw 90 deg after roll 90 deg (z-y-x: q = q_yaw q_roll): (1/2)(1, 1, 1, 1)
              ((math.pi / 2, 0.0, math.pi / 2), (0.5, 0.5, 0.5, 0.5))]


@pytest.mark.parametrize("euler,quat", EULER_QUAT)
@pytest.mark.parametrize("lib", ["numpy", "jax", "jit"])
def test_euler_to_quat_and_back_by_hand(euler, quat, lib):
    att = np.array(euler) if lib == "numpy" else jnp.asarray(euler, jnp.float64)
    to_q = jax.jit(R.euler_to_quat) if lib == "jit" else R.euler_to_quat
    q = to_q(att)
    assert isinstance(q, np.ndarray if lib == "numpy" else jax.Array)
    np.testing.assert_allclose(q, quat, atol=1e-15)
    if abs(euler[1]) < 1.0 and abs(euler[2]) < 3.0:  # away from gimbal lock and the yaw wrap
        np.testing.assert_allclose(R.quat_to_euler(q), euler, atol=1e-12)


def test_euler_to_matrix_by_hand():
    # yaw 90 deg: body x -> world y, body y -> world -x
    np.testing.assert_allclose(R.euler_to_matrix(np.array([0.0, 0.0, math.pi / 2])),
                               [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    # pitch 90 deg (nose up about y): body x -> world -z
    np.testing.assert_allclose(R.euler_to_matrix(jnp.asarray([0.0, math.pi / 2, 0.0])),
                               [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-15)
    # batched, and the same rotation as the quaternion (MuJoCo's quat -> matrix)
    e = np.array([[0.1, -0.2, 0.3], [0.4, 0.05, -1.2]])
    m = np.asarray(R.euler_to_matrix(jnp.asarray(e)))
    assert m.shape == (2, 3, 3)
    for k in range(2):
        ref = np.zeros(9)
        mujoco.mju_quat2Mat(ref, R.euler_to_quat(e[k]))
        np.testing.assert_allclose(m[k], ref.reshape(3, 3), atol=1e-15)
        np.testing.assert_allclose(R.quat_from_matrix(m[k]), R.euler_to_quat(e[k]), atol=1e-15)


def test_axis_angle_exp_log_mul_by_hand():
    z = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(R.axis_angle_quat(z, math.pi / 2), [S, 0, 0, S], atol=1e-15)
    axes = jnp.asarray([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    np.testing.assert_allclose(R.axis_angle_quat(axes, jnp.asarray([math.pi, math.pi / 2])),
                               [[0, 1, 0, 0], [S, 0, S, 0]], atol=1e-15)
    r = jnp.asarray([0.0, 0.0, math.pi / 2])
    np.testing.assert_allclose(R.quat_exp(r), [S, 0, 0, S], atol=1e-15)
    np.testing.assert_allclose(R.quat_exp(jnp.zeros(3)), [1, 0, 0, 0], atol=0)
    np.testing.assert_allclose(R.quat_log(R.quat_exp(r)), r, atol=1e-15)
    # d exp(r)/dr at r = 0 is [0; I/2] (the series), d log(q)/dq at the identity [0, 2 I]
    np.testing.assert_allclose(jax.jacfwd(R.quat_exp)(jnp.zeros(3)),
                               np.vstack([np.zeros(3), 0.5 * np.eye(3)]), atol=1e-15)
    np.testing.assert_allclose(jax.jacfwd(R.quat_log)(jnp.asarray([1.0, 0, 0, 0]))[:, 1:],
                               2 * np.eye(3), atol=1e-12)
    # two 90 deg yaws make 180 deg; yaw 90 then roll 90 (roll applied first): (1/2)(1, 1, 1, 1)
    qz, qx = jnp.asarray([S, 0, 0, S]), jnp.asarray([S, S, 0, 0])
    np.testing.assert_allclose(R.quat_mul(qz, qz), [0, 0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(R.quat_mul(qz, qx), [0.5, 0.5, 0.5, 0.5], atol=1e-15)
