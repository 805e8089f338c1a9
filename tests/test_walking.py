"""Planner and controller properties that keep walking clean and HyQ-like (CPU).

The swing foot must meet and leave the ground at zero horizontal speed in W
(else touchdowns register as slips on high-friction ground), touch down at the
planned time at a small downward speed, and the plan must be continuous; the
crawl must be quasi-static. Closed-loop checks: the JAX planner/controller
against C MuJoCo for a few seconds of trot on uniform ground, and four MJX
rollouts at corners of the ``random`` gait ranges against the walking-quality
targets of issue 14 (trunk attitude and roll rate in trot, trunk speed in
crawl, false slip labels); ``benchmarks/bench_walking.py`` measures the same
on 1024 rollouts per gait.
"""

import functools

import _csim
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxslip import robots  # noqa: E402
from jaxslip.model import controller, gait, labels, scenarios, simulate

HYQ = robots.load("hyq")

DT = 1e-3


def _plan(params, seconds, t0=0.0):
    t = jnp.arange(int(seconds / DT), dtype=jnp.float32) * DT + t0
    return jax.jit(jax.vmap(lambda tt: gait.gait_reference(HYQ, params, tt)))(t)


PARAMS = [
    gait.default_params(HYQ, "trot", 0.45, yaw_rate=0.08, vel_cmd_b=np.array([0.45, -0.04])),
    gait.default_params(HYQ, "trot", 0.1, period_s=0.6, duty=0.7),
    gait.default_params(HYQ, "crawl", 0.04, yaw_rate=-0.01),
]


@pytest.mark.parametrize("params", PARAMS)
def test_swing_feet_fixed_in_world_while_lifting_and_landing(params):
    ref = _plan(params, 6.0)
    # planned W velocity of a foot: its velocity in H plus the planned trunk
    # motion at the foot (v + omega x p, p the nominal foothold), also during
    # the speed ramp
    p = gait.nominal_footholds_b(HYQ, params.base_height_m)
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
    ground_z = float(gait.nominal_footholds_b(HYQ, params.base_height_m)[0, 2])
    z = np.asarray(ref.foot_pos_des_b[..., 2]) - ground_z
    vz = np.asarray(ref.foot_vel_des_b[..., 2])
    touchdown = np.argwhere(stance[1:] & ~stance[:-1])  # (k, leg): k swing, k + 1 stance
    assert len(touchdown) >= 4
    for k, leg in touchdown:
        assert abs(z[k + 1, leg]) < 2e-3
        v_td = HYQ.defaults.touchdown_speed_mps
        assert -1.2 * v_td < vz[k + 2, leg] < -0.8 * v_td
        # pressed STANCE_DEPTH_M into the ground once the press is over
        after = k + 1 + int(gait.press_s(HYQ) / DT) + 5
        if after < len(z) and stance[after, leg]:
            assert abs(z[after, leg] + HYQ.defaults.stance_depth_m) < 1e-4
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
    model = HYQ.mj_model()
    data = mujoco.MjData(model)
    data.qpos[2] = 0.6
    data.qpos[3] = 1.0
    full = np.zeros((model.nv, model.nv))
    for _ in range(3):
        q = HYQ.q_nominal + rng.uniform(-0.4, 0.4, 12)
        data.qpos[7:] = q
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        ref = np.stack([full[6 + 3 * i : 9 + 3 * i, 6 + 3 * i : 9 + 3 * i] for i in range(4)])
        got = np.asarray(controller.leg_inertia(HYQ, jnp.asarray(q, jnp.float32)))
        np.testing.assert_allclose(got, ref, atol=1e-5)


def test_control_is_jittable_vmappable_float32():
    n = 3
    params = jax.tree.map(
        lambda x: jnp.broadcast_to(x, (n,) + x.shape), controller.default_params(HYQ)
    )
    gp = jax.tree.map(
        lambda x: jnp.broadcast_to(x, (n,) + x.shape), gait.default_params(HYQ, "trot")
    )
    q = jnp.tile(jnp.asarray(HYQ.q_nominal, jnp.float32), (n, 1))
    state = jax.vmap(controller.init_state)(q)
    robot = controller.RobotState(
        base_pos_w=jnp.tile(jnp.array([0.0, 0.0, HYQ.nominal_height_m]), (n, 1)),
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
        ref = jax.vmap(lambda g: gait.gait_reference(HYQ, g, t))(gp)
        control = functools.partial(controller.control, HYQ)
        return jax.vmap(control)(params, state, robot, ref, gp.base_height_m)

    for t in (0.0, 0.9, 1.3):
        state, cmd = step(params, state, robot, gp, jnp.float32(t))
    for leaf in jax.tree.leaves((state, cmd)):
        assert leaf.dtype == jnp.float32
        assert np.all(np.isfinite(np.asarray(leaf)))
    assert cmd.tau.shape == (n, 12)
    assert np.abs(np.asarray(cmd.tau)).max() <= 150.0


def test_trot_on_uniform_ground_has_clean_touchdowns():
    """C MuJoCo closed loop, trot 0.4 m/s on mu 0.8: upright, few slip labels."""
    params = _csim.unbatch(scenarios.uniform_ground(HYQ, "trot", 0.4, 0.8))
    n = 3000
    out = _csim.closed_loop(params, n)
    height = out["qpos"][:, 2]
    assert height.min() > 0.55
    assert out["qpos"][-1, 0] > 0.7 * 0.4 * (n * DT - gait.STAND_S - 0.5 * gait.RAMP_S)
    contact, slip = labels.slip_labels(
        out["contact_force_n"], out["foot_vel_w"], HYQ.defaults.label_contact_min_n
    )
    contact, slip = np.asarray(contact)[1000:], np.asarray(slip)[1000:]
    assert np.all(contact.mean(0) > 0.4)
    # before the swing/touchdown rework: 1-4 % per leg
    assert np.all(slip.mean(0) < 0.01), slip.mean(0)


def _support_margin_m(feet_xy, com_xy):
    """Signed distance [m] of com_xy inside the triangle feet_xy (3, 2) (negative: outside)."""
    margins = []
    for a in range(3):
        p, q, r = feet_xy[a], feet_xy[(a + 1) % 3], feet_xy[(a + 2) % 3]
        d = q - p
        n = np.array([-d[1], d[0]]) / np.linalg.norm(d)
        n = n if n @ (r - p) > 0 else -n
        margins.append(n @ (com_xy - p))
    return min(margins)


# corners of the `random` crawl ranges: slowest and fastest sway, shortest slot
CRAWL_CORNERS = [
    gait.default_params(HYQ, "crawl", v, period_s=p, crawl_sway_m=a)
    for v, p, a in ((0.01, 2.0, 0.04), (0.04, 1.5, 0.055), (0.04, 2.0, 0.04), (0.01, 1.5, 0.055))
]


@pytest.mark.parametrize("params", CRAWL_CORNERS)
def test_crawl_plan_is_quasi_static(params):
    """Every crawl swing leaves the CoM >= 2.5 cm inside the support triangle; the
    planned trunk moves at <= 0.075 m/s after the start (SPEC §7: <= 0.05 forward)."""
    ref = _plan(params, 14.0)
    stance = np.asarray(ref.stance)
    feet = np.asarray(ref.foot_pos_des_b[..., :2])
    com = HYQ.com_nominal_b[:2]
    t = np.arange(len(stance)) * DT
    worst = np.inf
    for k in np.where(stance.sum(1) == 3)[0][::10]:
        worst = min(worst, _support_margin_m(feet[k, stance[k]], com))
    assert worst > 0.025, worst
    # one leg at a time, in the order LH -> LF -> RH -> RF
    assert stance.sum(1).min() == 3
    lift = [int(np.argmax(~stance[:, leg])) for leg in range(4)]
    assert np.argsort(lift).tolist() == list(gait.CRAWL_ORDER)
    speed = np.linalg.norm(np.asarray(ref.base_vel_des_b), axis=-1)
    assert speed[t > 2.0].max() < 0.075, speed[t > 2.0].max()


# Closed loop in MJX at corners of the `random` ranges, uniform ground (mu 0.8).
# Batch 4 and 250-step chunks as in test_simulate.py, so that one pytest run
# compiles the rollout once.
WALK_BATCH, WALK_CHUNK, WALK_SECONDS, WALK_SKIP = 4, 250, 6.0, 2000
WALK_GAITS = [
    # the trot corner with the longest two-foot phases, turning and sidestepping
    gait.default_params(
        HYQ, "trot", 0.5, period_s=0.8, duty=0.6, yaw_rate=0.1, vel_cmd_b=np.array([0.5, 0.05])
    ),
    gait.default_params(HYQ, "trot", 0.1, period_s=0.6, duty=0.7),
    gait.default_params(HYQ, "crawl", 0.04, period_s=1.5, crawl_sway_m=0.055),  # fastest crawl
    gait.default_params(HYQ, "crawl", 0.01, period_s=2.0, crawl_sway_m=0.04, yaw_rate=-0.01),
]


@pytest.fixture(scope="module")
def walk_run():
    base = _csim.unbatch(scenarios.uniform_ground(HYQ, "trot", 0.3, 0.8))
    params = jax.tree.map(lambda *x: jnp.stack(x), *(base._replace(gait=g) for g in WALK_GAITS))
    keys = scenarios.sim_keys(0, np.arange(WALK_BATCH))
    n = int(WALK_SECONDS / DT)
    return simulate.simulate_batch(
        HYQ, simulate.make_model(HYQ), params, keys, n, chunk_steps=WALK_CHUNK
    )


def _roll_pitch_deg(quat_w):
    w, x, y, z = (quat_w[..., i] for i in range(4))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    return np.degrees(roll), np.degrees(pitch)


def test_walks_at_the_range_corners(walk_run):
    out = walk_run
    assert out["valid"].all(), out["valid"]
    # progress along the commanded heading: >= 80 % of the commanded travel
    for i, g in enumerate(WALK_GAITS):
        travel = np.linalg.norm(out["base_pos_w"][i, -1, :2] - out["base_pos_w"][i, WALK_SKIP, :2])
        cmd = float(np.linalg.norm(g.vel_cmd_b)) * (WALK_SECONDS - WALK_SKIP * DT)
        assert travel > 0.8 * cmd, (i, travel, cmd)


def test_trot_holds_the_trunk_level(walk_run):
    """Issue 14: |roll|, |pitch| 99th percentile <= 1.5 deg, roll-rate std <= 0.15 rad/s."""
    out = walk_run
    roll, pitch = _roll_pitch_deg(out["base_quat_w"][:2, WALK_SKIP:])
    assert np.percentile(np.abs(roll), 99) <= 1.5, np.percentile(np.abs(roll), 99)
    assert np.percentile(np.abs(pitch), 99) <= 1.5, np.percentile(np.abs(pitch), 99)
    # noise-free sensors: the gyro reads the trunk's angular velocity in B
    rate = out["imu_gyro_b"][:2, WALK_SKIP:]
    assert rate[..., 0].std() <= 0.15 and rate[..., 1].std() <= 0.15, rate.std((0, 1))


def test_crawl_moves_the_trunk_slowly(walk_run):
    """Issue 14: trunk horizontal speed 99th percentile <= 0.08 m/s in crawl."""
    speed = np.linalg.norm(walk_run["base_vel_w"][2:, WALK_SKIP:, :2], axis=-1)
    assert np.percentile(speed, 99) <= 0.08, np.percentile(speed, 99, axis=1)
    roll, pitch = _roll_pitch_deg(walk_run["base_quat_w"][2:, WALK_SKIP:])
    assert np.abs(roll).max() < 1.0 and np.abs(pitch).max() < 1.0


def test_few_false_slip_labels_on_uniform_ground(walk_run):
    """Issue 14: <= 0.1 % of contact samples labelled slip, per leg, in both gaits."""
    contact = walk_run["contact_true"][:, WALK_SKIP:]
    slip = walk_run["slip_label"][:, WALK_SKIP:]
    for gait_rows in (slice(0, 2), slice(2, 4)):
        frac = slip[gait_rows].sum((0, 1)) / contact[gait_rows].sum((0, 1))
        assert np.all(frac <= 1e-3), frac
