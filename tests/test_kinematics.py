"""Kinematics against MuJoCo's own site positions and Jacobians (SPEC §2)."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxslip.model import hyq, kinematics

N_CONFIGS = 300


@pytest.fixture(scope="module")
def mujoco_reference():
    """Random configurations within joint limits and MuJoCo's answers for them."""
    rng = np.random.default_rng(7)
    model = hyq.hyq_model()
    data = mujoco.MjData(model)
    lo, hi = hyq.joint_limits()
    q = rng.uniform(lo, hi, size=(N_CONFIGS, 12))
    qd = rng.normal(scale=3.0, size=(N_CONFIGS, 12))
    pos = np.zeros((N_CONFIGS, 4, 3))
    vel = np.zeros((N_CONFIGS, 4, 3))
    jac = np.zeros((N_CONFIGS, 4, 3, 3))
    jac_site = np.zeros((3, model.nv))
    for n in range(N_CONFIGS):
        data.qpos[:] = 0.0
        data.qpos[3] = 1.0  # trunk at the world origin, identity orientation: W = B
        data.qpos[7:] = q[n]
        data.qvel[:] = 0.0
        data.qvel[6:] = qd[n]
        mujoco.mj_forward(model, data)
        for i, site in enumerate(hyq.FOOT_SITES):
            pos[n, i] = data.site(site).xpos
            mujoco.mj_jacSite(model, data, jac_site, None, model.site(site).id)
            jac[n, i] = jac_site[:, 6 + 3 * i : 9 + 3 * i]
            vel[n, i] = jac_site[:, 6:] @ qd[n]
        # feet depend only on their own leg's joints
        assert np.all(jac_site[:, 6:15] == 0.0)
    return q, qd, pos, vel, jac


def test_float64_matches_mujoco(mujoco_reference):
    q, qd, pos, vel, jac = mujoco_reference
    with jax.enable_x64(True):
        p = np.asarray(kinematics.foot_positions(jnp.asarray(q)))
        v = np.asarray(kinematics.foot_velocities(jnp.asarray(q), jnp.asarray(qd)))
        j = np.asarray(kinematics.leg_jacobians(jnp.asarray(q)))
        assert p.dtype == np.float64
    assert np.abs(p - pos).max() <= 1e-6
    assert np.abs(v - vel).max() <= 1e-6
    assert np.abs(j - jac).max() <= 1e-6


def test_float32_error_is_small(mujoco_reference):
    q, qd, pos, vel, _ = mujoco_reference
    p = np.asarray(kinematics.foot_positions(q.astype(np.float32)))
    v = np.asarray(kinematics.foot_velocities(q.astype(np.float32), qd.astype(np.float32)))
    assert p.dtype == np.float32
    # float32 error measured 2026-12-12: ~1e-7 m, ~1e-6 m/s (stated in README).
    assert np.abs(p - pos).max() < 2e-6
    assert np.abs(v - vel).max() < 2e-5


@pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
def test_any_batch_shape_jit_vmap(batch, mujoco_reference):
    q, qd, pos, vel, _ = mujoco_reference
    n = int(np.prod(batch)) if batch else 1
    qb = q[:n].reshape(batch + (12,)).astype(np.float32)
    qdb = qd[:n].reshape(batch + (12,)).astype(np.float32)
    p = jax.jit(kinematics.foot_positions)(qb)
    v = jax.jit(kinematics.foot_velocities)(qb, qdb)
    assert p.shape == batch + (4, 3) and v.shape == batch + (4, 3)
    np.testing.assert_allclose(np.asarray(p).reshape(n, 4, 3), pos[:n], atol=2e-6)
    pv = jax.vmap(kinematics.foot_positions)(q[:4].astype(np.float32))
    np.testing.assert_allclose(np.asarray(pv), pos[:4], atol=2e-6)


def test_solve3_matches_numpy(rng):
    a = rng.normal(size=(50, 3, 3)) + 3 * np.eye(3)
    b = rng.normal(size=(50, 3))
    with jax.enable_x64(True):
        x = np.asarray(kinematics.solve3(jnp.asarray(a), jnp.asarray(b)))
    np.testing.assert_allclose(x, np.linalg.solve(a, b[..., None])[..., 0], rtol=1e-10, atol=1e-12)
