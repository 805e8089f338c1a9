"""Planner and controller properties that keep walking clean (small, CPU).

The swing foot must meet and leave the ground at zero horizontal speed in W
(else touchdowns register as slips on high-friction ground), touch down at the
planned time at a small downward speed, and the plan must be continuous. The
closed-loop check runs the JAX planner/controller against C MuJoCo for a few
seconds of trot on uniform ground.
"""

import _csim
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxslip.model import controller, gait, hyq, labels, scenarios

DT = 1e-3


def _plan(params, seconds, t0=0.0):
    t = jnp.arange(int(seconds / DT), dtype=jnp.float32) * DT + t0
    return jax.jit(jax.vmap(gait.gait_reference, in_axes=(None, 0)))(params, t)


PARAMS = [
    gait.default_params("trot", 0.45, yaw_rate=0.08, vel_cmd_b=np.array([0.45, -0.04])),
    gait.default_params("trot", 0.1, period_s=0.6, duty=0.7),
    gait.default_params("crawl", 0.04, yaw_rate=-0.01),
]


@pytest.mark.parametrize("params", PARAMS)
def test_swing_feet_fixed_in_world_while_lifting_and_landing(params):
    ref = _plan(params, 6.0)
    # planned W velocity of a foot: its velocity in H plus the planned trunk
    # motion at the foot (v + omega x p, p the nominal foothold), also during
    # the speed ramp
    p = gait.nominal_footholds_b(params.base_height_m)
    trunk = ref.base_vel_des_b[:, None, :] + ref.yaw_rate_des[:, None, None] * jnp.stack(
        [-p[:, 1], p[:, 0]], -1
    )
    v_ground = np.asarray(ref.foot_vel_des_b[..., :2] + trunk)
    lock = np.asarray(ref.swing_lock) > 0.5
    assert lock.sum() > 100
    assert np.abs(v_ground[lock]).max() < 1e-3
    # the swing really moves the foot forward in between
    swing = ~np.asarray(ref.stance)
    assert np.abs(v_ground[swing & ~lock]).max() > 0.1


@pytest.mark.parametrize("params", PARAMS)
def test_touchdown_at_ground_level_with_small_downward_speed(params):
    ref = _plan(params, 9.0)
    stance = np.asarray(ref.stance)
    ground_z = float(gait.nominal_footholds_b(params.base_height_m)[0, 2])
    z = np.asarray(ref.foot_pos_des_b[..., 2]) - ground_z
    vz = np.asarray(ref.foot_vel_des_b[..., 2])
    touchdown = np.argwhere(stance[1:] & ~stance[:-1])  # (k, leg): k swing, k + 1 stance
    assert len(touchdown) >= 4
    for k, leg in touchdown:
        assert abs(z[k + 1, leg]) < 2e-3
        assert -1.2 * gait.TOUCHDOWN_SPEED < vz[k + 2, leg] < -0.8 * gait.TOUCHDOWN_SPEED
        # pressed STANCE_DEPTH_M into the ground once the press is over
        after = k + 1 + int(gait.PRESS_S / DT) + 5
        if after < len(z) and stance[after, leg]:
            assert abs(z[after, leg] + gait.STANCE_DEPTH_M) < 1e-4
    # swing feet clear the ground by the step height
    assert z[~stance].max() == pytest.approx(float(params.step_height_m), abs=2e-3)


@pytest.mark.parametrize("params", PARAMS)
def test_plan_is_continuous(params):
    ref = _plan(params, 8.0)
    pos = np.asarray(ref.foot_pos_des_b)
    vel = np.asarray(ref.foot_vel_des_b)
    step = np.abs(np.diff(pos, axis=0)).max()
    assert step < 3e-3  # < 3 m/s anywhere
    # horizontal velocities are the derivatives of the positions (the height
    # starts its rise with a jump in speed at lift-off, by design)
    np.testing.assert_allclose(
        np.diff(pos[..., :2], axis=0) / DT, 0.5 * (vel[1:, :, :2] + vel[:-1, :, :2]), atol=0.05
    )
    for field in ("load", "ground_weight"):
        assert np.abs(np.diff(np.asarray(getattr(ref, field)), axis=0)).max() < 0.1, field


def test_leg_inertia_matches_mujoco_mass_matrix(rng):
    model = hyq.hyq_model()
    data = mujoco.MjData(model)
    data.qpos[2] = 0.6
    data.qpos[3] = 1.0
    full = np.zeros((model.nv, model.nv))
    for _ in range(3):
        q = hyq.Q_NOMINAL + rng.uniform(-0.4, 0.4, 12)
        data.qpos[7:] = q
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        ref = np.stack([full[6 + 3 * i : 9 + 3 * i, 6 + 3 * i : 9 + 3 * i] for i in range(4)])
        got = np.asarray(controller.leg_inertia(jnp.asarray(q, jnp.float32)))
        np.testing.assert_allclose(got, ref, atol=1e-5)


def test_control_is_jittable_vmappable_float32():
    n = 3
    params = jax.tree.map(
        lambda x: jnp.broadcast_to(x, (n,) + x.shape), controller.default_params()
    )
    gp = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), gait.default_params("trot"))
    q = jnp.tile(jnp.asarray(hyq.Q_NOMINAL, jnp.float32), (n, 1))
    state = jax.vmap(controller.init_state)(q)
    robot = controller.RobotState(
        base_pos_w=jnp.tile(jnp.array([0.0, 0.0, hyq.nominal_base_height()]), (n, 1)),
        base_quat_w=jnp.tile(jnp.array([1.0, 0.0, 0.0, 0.0]), (n, 1)),
        base_vel_w=jnp.zeros((n, 3)),
        base_angvel_b=jnp.zeros((n, 3)),
        q=q,
        qd=jnp.zeros((n, 12)),
        bias_legs=jnp.zeros((n, 12)),
        contact=jnp.ones((n, 4), bool),
    )

    @jax.jit
    def step(params, state, robot, gp, t):
        ref = jax.vmap(gait.gait_reference, in_axes=(0, None))(gp, t)
        return jax.vmap(controller.control)(params, state, robot, ref, gp.base_height_m)

    for t in (0.0, 0.9, 1.3):
        state, cmd = step(params, state, robot, gp, jnp.float32(t))
    for leaf in jax.tree.leaves((state, cmd)):
        assert leaf.dtype == jnp.float32
        assert np.all(np.isfinite(np.asarray(leaf)))
    assert cmd.tau.shape == (n, 12)
    assert np.abs(np.asarray(cmd.tau)).max() <= hyq.TORQUE_LIMIT_NM


def test_trot_on_uniform_ground_has_clean_touchdowns():
    """C MuJoCo closed loop, trot 0.4 m/s on mu 0.8: upright, few slip labels."""
    params = _csim.unbatch(scenarios.uniform_ground("trot", 0.4, 0.8))
    n = 3000
    out = _csim.closed_loop(params, n)
    height = out["qpos"][:, 2]
    assert height.min() > 0.55
    assert out["qpos"][-1, 0] > 0.7 * 0.4 * (n * DT - gait.STAND_S - 0.5 * gait.RAMP_S)
    contact, slip = labels.slip_labels(out["contact_force_n"], out["foot_vel_w"])
    contact, slip = np.asarray(contact)[1000:], np.asarray(slip)[1000:]
    assert np.all(contact.mean(0) > 0.4)
    # before the swing/touchdown rework: 1-4 % per leg
    assert np.all(slip.mean(0) < 0.01), slip.mean(0)
