"""Kinematics against MuJoCo's own site positions and Jacobians (SPEC §2), every shipped robot."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxslip import robots
from jaxslip.model import kinematics

N_CONFIGS = 300


@pytest.fixture(scope="module", params=robots.shipped())
def robot(request):
    return robots.load(request.param)


@pytest.fixture(scope="module")
def mujoco_reference(robot):
    """Random configurations within joint limits and MuJoCo's answers for them."""
    rng = np.random.default_rng(7)
    model = robot.mj_model()
    data = mujoco.MjData(model)
    q = rng.uniform(robot.joint_lower, robot.joint_upper, size=(N_CONFIGS, 12))
    qd = rng.normal(scale=3.0, size=(N_CONFIGS, 12))
    pos = np.zeros((N_CONFIGS, 4, 3))
    vel = np.zeros((N_CONFIGS, 4, 3))
    jac = np.zeros((N_CONFIGS, 4, 3, 3))
    jac_site = np.zeros((3, model.nv))
    qpos, dofs = list(robot.qpos_index), list(robot.dof_index)
    for n in range(N_CONFIGS):
        data.qpos[:] = 0.0
        data.qpos[3] = 1.0  # trunk at the world origin, identity orientation: W = B
        data.qpos[qpos] = q[n]
        data.qvel[:] = 0.0
        data.qvel[dofs] = qd[n]
        mujoco.mj_forward(model, data)
        for i, site in enumerate(robot.foot_sites):
            pos[n, i] = data.site(site).xpos
            mujoco.mj_jacSite(model, data, jac_site, None, model.site(site).id)
            leg = dofs[3 * i : 3 * i + 3]
            jac[n, i] = jac_site[:, leg]
            vel[n, i] = jac_site[:, dofs] @ qd[n]
            # feet depend only on their own leg's joints
            others = [d for d in dofs if d not in leg]
            assert np.all(jac_site[:, others] == 0.0)
    return q, qd, pos, vel, jac


def test_float64_matches_mujoco(robot, mujoco_reference):
    q, qd, pos, vel, jac = mujoco_reference
    with jax.enable_x64(True):
        p = np.asarray(kinematics.foot_positions(robot, jnp.asarray(q)))
        v = np.asarray(kinematics.foot_velocities(robot, jnp.asarray(q), jnp.asarray(qd)))
        j = np.asarray(kinematics.leg_jacobians(robot, jnp.asarray(q)))
        jf = np.asarray(kinematics.leg_jacobian(robot, jnp.asarray(q[0, 3:6]), 1))
        assert p.dtype == np.float64
    assert np.abs(p - pos).max() <= 1e-12
    assert np.abs(v - vel).max() <= 1e-10
    assert np.abs(j - jac).max() <= 1e-12
    np.testing.assert_allclose(jf, jac[0, 1], atol=1e-12)  # forward-mode autodiff, one leg


def test_float32_error_is_small(robot, mujoco_reference):
    q, qd, pos, vel, _ = mujoco_reference
    p = np.asarray(kinematics.foot_positions(robot, q.astype(np.float32)))
    v = np.asarray(kinematics.foot_velocities(robot, q.astype(np.float32), qd.astype(np.float32)))
    assert p.dtype == np.float32
    # issue 19's target: every shipped robot within 1e-5 m of MuJoCo in float32
    # (HyQ measured 2026-12-12: ~1e-7 m, ~1e-6 m/s; stated in README)
    assert np.abs(p - pos).max() < 2e-6
    assert np.abs(v - vel).max() < 2e-5


@pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
def test_any_batch_shape_jit_vmap(robot, batch, mujoco_reference):
    q, qd, pos, vel, _ = mujoco_reference
    n = int(np.prod(batch)) if batch else 1
    qb = q[:n].reshape(batch + (12,)).astype(np.float32)
    qdb = qd[:n].reshape(batch + (12,)).astype(np.float32)
    p = jax.jit(kinematics.foot_positions, static_argnums=0)(robot, qb)
    v = jax.jit(kinematics.foot_velocities, static_argnums=0)(robot, qb, qdb)
    assert p.shape == batch + (4, 3) and v.shape == batch + (4, 3)
    np.testing.assert_allclose(np.asarray(p).reshape(n, 4, 3), pos[:n], atol=2e-6)
    pv = jax.vmap(lambda x: kinematics.foot_positions(robot, x))(q[:4].astype(np.float32))
    np.testing.assert_allclose(np.asarray(pv), pos[:4], atol=2e-6)


def test_solve3_matches_numpy(rng):
    a = rng.normal(size=(50, 3, 3)) + 3 * np.eye(3)
    b = rng.normal(size=(50, 3))
    with jax.enable_x64(True):
        x = np.asarray(kinematics.solve3(jnp.asarray(a), jnp.asarray(b)))
    np.testing.assert_allclose(x, np.linalg.solve(a, b[..., None])[..., 0], rtol=1e-10, atol=1e-12)
