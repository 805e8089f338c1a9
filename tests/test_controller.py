"""The controller's building blocks against references (fast; the walking tests are slow)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxslip import (
    robots,  # noqa: E402
    rotations,
)
from jaxslip.detect import focchi
from jaxslip.model import controller, gait, kinematics

HYQ = robots.load("hyq")


def _random_spd(rng, n_mat, n, cond=1e3):
    """SPD matrices with eigenvalues log-uniform in [1, cond] (a random rotation each)."""
    out = np.zeros((n_mat, n, n))
    for i in range(n_mat):
        u, _ = np.linalg.qr(rng.normal(size=(n, n)))
        lam = np.exp(rng.uniform(0.0, np.log(cond), n))
        out[i] = (u * lam) @ u.T
    return out


@pytest.mark.parametrize("n", [3, 6])
def test_solve_spd_matches_numpy_float64(rng, n):
    a = _random_spd(rng, 200, n)
    b = rng.normal(size=(200, n))
    expect = np.linalg.solve(a, b[..., None])[..., 0]
    with jax.enable_x64(True):
        x = np.asarray(jax.jit(kinematics.solve_spd)(jnp.asarray(a), jnp.asarray(b)))
    assert x.dtype == np.float64
    np.testing.assert_allclose(x, expect, rtol=1e-10, atol=1e-12 * np.abs(expect).max())


def test_solve_spd_matches_numpy_float32(rng):
    a = _random_spd(rng, 500, 6, cond=1e2)
    b = rng.normal(size=(500, 6))
    expect = np.linalg.solve(a, b[..., None])[..., 0]
    x = np.asarray(kinematics.solve_spd(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32)))
    assert x.dtype == np.float32
    err = np.abs(x - expect).max(-1) / np.abs(expect).max(-1)
    assert err.max() < 1e-4  # cond <= 1e2: ~cond * eps_f32
    # a single (unbatched) system, as in the controller
    x0 = np.asarray(kinematics.solve_spd(jnp.asarray(a[0], jnp.float32), jnp.asarray(b[0])))
    np.testing.assert_allclose(x0, x[0], rtol=1e-6, atol=1e-6)


def _skew(r):
    return np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])


def _wrench_matrix(lever):
    """A (6, 12): stacked forces -> (total force, total moment about the CoM)."""
    return np.concatenate(
        [np.tile(np.eye(3), (1, 4)), np.concatenate([_skew(r) for r in lever], 1)]
    )


def _wrench_reference(wrench, lever, load, mu, scale=1.0):
    """distribute_wrench in numpy float64, with numpy.linalg.solve (the former formulation)."""
    s = np.array([1.0, 1.0, 1.0, scale, scale, scale])
    a = s[:, None] * _wrench_matrix(lever)
    w = np.repeat(load, 3)
    awat = (a * w[None, :]) @ a.T + 1e-3 * np.eye(6)
    f = ((w[:, None] * a.T) @ np.linalg.solve(awat, s * wrench)).reshape(4, 3)
    fz = np.maximum(f[:, 2], 0.0)
    ft_norm = np.linalg.norm(f[:, :2], axis=-1)
    scale = np.minimum(1.0, mu * fz / np.maximum(ft_norm, 1e-9))
    return np.concatenate([f[:, :2] * scale[:, None], fz[:, None]], -1)


@pytest.mark.parametrize("scale", [1.0, float(controller.default_params(HYQ).moment_scale_per_m)])
def test_distribute_wrench_unchanged_on_realistic_inputs(rng, scale):
    params = controller.default_params(HYQ)
    mass, com = float(params.mass_kg), np.asarray(params.com_b)
    feet = np.asarray(gait.nominal_footholds_b(HYQ, jnp.float32(0.6)))
    patterns = np.array(
        [[1, 1, 1, 1], [0, 1, 1, 1], [1, 0, 1, 1], [1, 1, 0, 1], [1, 1, 1, 0], [1, 0, 0, 1],
         [0, 1, 1, 0], [0, 0, 0, 0], [1, 1, 0, 0]], float,
    )  # fmt: skip
    fn = jax.jit(controller.distribute_wrench)
    worst = 0.0
    for _ in range(300):
        lever = feet - com + rng.normal(scale=0.03, size=(4, 3))
        load = patterns[rng.integers(len(patterns))] * rng.uniform(0.3, 1.0, 4)
        load = np.where(rng.uniform(size=4) < 0.7, np.round(load), load)  # mostly 0 / 1
        force = [rng.normal(scale=150), rng.normal(scale=150), mass * 9.81 + rng.normal(scale=200)]
        wrench = np.concatenate([force, rng.normal(scale=60.0, size=3)])
        expect = _wrench_reference(wrench, lever, load, 0.5, scale)
        got = np.asarray(
            fn(
                *(jnp.asarray(x, jnp.float32) for x in (wrench, lever, load)),
                jnp.float32(0.5),
                jnp.float32(scale),
            )
        )
        worst = max(worst, np.abs(got - expect).max() / max(np.abs(expect).max(), 1.0))
    # the moment weight k raises the condition of the 6x6 system (~k^2 for
    # the moment rows): in float32 the split then agrees with float64 to
    # ~1e-3 of the largest force (0.5 N of ~500 N; 9e-4 worst measured)
    assert worst <= (1e-4 if scale == 1.0 else 2e-3), worst


@pytest.mark.parametrize("pair", [(0, 3), (1, 2)])
def test_moment_priority_on_two_diagonal_feet(pair):
    """Trot support: the moment about the CoM is met, the horizontal force gives way.

    With two feet no force makes a moment about the line through them, so a
    wrench (weight, zero moment) with the CoM off that line cannot be met; the
    least-squares split with moment rows weighted by k puts the error into the
    force as k grows (the CoM accelerates sideways, the trunk does not roll).
    """
    params = controller.default_params(HYQ)
    mass, com = float(params.mass_kg), np.asarray(params.com_b)
    feet = np.asarray(gait.nominal_footholds_b(HYQ, jnp.float32(0.6)))
    d = feet[pair[1], :2] - feet[pair[0], :2]
    normal = np.array([-d[1], d[0], 0.0]) / np.linalg.norm(d)
    lever = feet - com + 0.04 * normal  # the CoM ~4 cm off the line between the feet
    load = np.zeros(4)
    load[list(pair)] = 1.0
    wrench = np.array([0.0, 0.0, mass * 9.81, 0.0, 0.0, 0.0])
    errors = {}
    for scale in (1.0, float(params.moment_scale_per_m)):
        f = np.asarray(
            controller.distribute_wrench(
                *(jnp.asarray(x, jnp.float32) for x in (wrench, lever, load)),
                jnp.float32(10.0),  # no cone clipping
                jnp.float32(scale),
            ),
            np.float64,
        )
        achieved = _wrench_matrix(lever) @ f.reshape(12)
        errors[scale] = (np.linalg.norm(achieved[3:]), np.linalg.norm(achieved[:3] - wrench[:3]))
        np.testing.assert_allclose(f[[i for i in range(4) if i not in pair]], 0.0, atol=1e-3)
    (m1, f1), (mk, fk) = errors.values()
    assert m1 > 10.0  # k = 1: a large share of the tipping moment stays
    assert mk < 0.05 * m1, errors  # k = 10: the moment is met (~1 / (1 + (k h)^2) left)
    assert fk > f1  # ... and the horizontal force gives way


def test_leg_kinematics_matches_the_per_leg_chain(rng):
    lo, hi = (HYQ.joint_lower, HYQ.joint_upper)
    q = rng.uniform(lo, hi, size=(20, 12))
    with jax.enable_x64(True):
        kin = kinematics.leg_kinematics(HYQ, jnp.asarray(q))
        for leg in range(4):
            q_leg = jnp.asarray(q[:, 3 * leg : 3 * leg + 3])
            per_leg = {"in_axes": (None, 0, None)}
            rots, poss = jax.vmap(kinematics.leg_link_frames, **per_leg)(HYQ, q_leg, leg)
            foot = jax.vmap(kinematics.leg_foot_position, **per_leg)(HYQ, q_leg, leg)
            jac = jax.vmap(kinematics.leg_jacobian, **per_leg)(HYQ, q_leg, leg)  # autodiff
            np.testing.assert_allclose(kin.link_rot[:, leg], rots, atol=1e-14)
            np.testing.assert_allclose(kin.link_pos[:, leg], poss, atol=1e-14)
            np.testing.assert_allclose(kin.foot_pos[:, leg], foot, atol=1e-14)
            np.testing.assert_allclose(kin.jac[:, leg], jac, atol=1e-14)
    one = kinematics.leg_kinematics(HYQ, jnp.asarray(q[0], jnp.float32))
    assert one.foot_pos.shape == (4, 3) and one.jac.shape == (4, 3, 3)
    assert one.link_rot.shape == (4, 3, 3, 3) and one.axis_b.shape == (4, 3, 3)


def test_one_quaternion_conversion(rng):
    quat = rng.normal(size=(10, 4))
    mat_np = rotations.quat_to_mat(quat)  # numpy in float64
    assert isinstance(mat_np, np.ndarray) and mat_np.dtype == np.float64
    np.testing.assert_allclose(mat_np @ mat_np.transpose(0, 2, 1), np.tile(np.eye(3), (10, 1, 1)),
                               atol=1e-14)  # fmt: skip
    mat_j = np.asarray(rotations.quat_to_mat(jnp.asarray(quat, jnp.float32)))
    np.testing.assert_allclose(mat_j, mat_np, atol=1e-6)
    np.testing.assert_allclose(np.asarray(controller.quat_to_mat(jnp.asarray(quat[3]))), mat_j[3])
    assert focchi.quat_to_rotmat is rotations.quat_to_mat
