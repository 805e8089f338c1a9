"""The slip-aware filter (jaxslip.estimate, SPEC §11).

Oracles: a float64 numpy reference written apart (``_estimate_reference``:
dense 6x6 algebra, textbook stacked-measurement Kalman update), a synthetic
log built from known motion (a foot sliding in W), and an MJX rollout on
uniform ground (true base velocity). The JAX ``step`` is the definition; the
streaming step is checked against it.
"""

import re

import _estimate_reference as ref
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxslip import estimate
from jaxslip.estimate import FilterInputs, FilterParams, StreamingFilter

PARAMS = {
    "no_bias": FilterParams(),
    "bias": FilterParams(sigma_bias=0.01),
    "lse": FilterParams(sigma_bias=0.002, gate=estimate.LSE_GATE, restore_weight=1.0),
}


def _random_log(rng, T, contact_p=0.6, slip_p=0.05, soft_contact=False):
    """A random log that exercises the gate: noisy legs, some slipping feet, swings."""
    v_true = np.cumsum(rng.normal(0.0, 0.01, (T, 3)), axis=0)
    omega = rng.normal(0.0, 0.4, (T, 3))
    grav = rng.normal([0.0, 0.0, -1.0], 0.1, (T, 3))
    grav /= np.linalg.norm(grav, axis=-1, keepdims=True)
    acc = rng.normal(0.0, 0.5, (T, 3)) - 9.81 * grav
    pos = rng.normal([0.3, 0.2, -0.6], 0.1, (T, 4, 3))
    z = v_true[:, None, :] + rng.normal(0.0, 0.03, (T, 4, 3))
    z += (rng.random((T, 4, 1)) < slip_p) * rng.normal(0.0, 0.4, (T, 4, 3))  # slips
    vel = -z - np.cross(omega[:, None, :], pos)
    if soft_contact:
        contact = rng.random((T, 4)) * (rng.random((T, 4)) < contact_p)
    else:
        contact = rng.random((T, 4)) < contact_p
    dt = np.full(T, 1e-3)
    dt[0] = 0.0
    return FilterInputs(dt, omega, acc, grav, pos, vel, contact)


def _ref_log(u):
    return {k: np.asarray(v, np.float64) for k, v in u._asdict().items()}


_run64 = jax.jit(estimate.run)


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


@pytest.mark.parametrize("name", sorted(PARAMS))
def test_float64_matches_numpy_reference(rng, name):
    params = PARAMS[name]
    u = _random_log(rng, 400)
    with jax.enable_x64(True):
        state, out = _run64(u, params)
        out = jax.tree.map(np.asarray, out)
        cov = np.asarray(state.cov)
    (x_ref, p_ref), o_ref = ref.run(_ref_log(u), params._asdict())
    # the log must exercise both the gate and LSE's restoration
    stance = np.asarray(u.contact)
    assert 0.02 < ((o_ref["weight"] == 0) & stance).mean() < 0.5
    none_passed = (stance & (o_ref["mahalanobis"] < params.gate)).sum(-1) == 0
    assert (none_passed & stance.any(-1)).sum() >= 5
    for key in ("base_vel_b", "innovation_b", "mahalanobis", "weight"):
        assert _rel(getattr(out, key), o_ref[key]) < 1e-10, key
    assert _rel(cov, p_ref) < 1e-10
    assert _rel(np.asarray(state.bias_acc_b), x_ref[3:]) < 1e-10 or name == "no_bias"


def test_soft_float64_matches_numpy_reference(rng):
    params = PARAMS["bias"]
    u = _random_log(rng, 300, soft_contact=True)
    with jax.enable_x64(True):
        _, out = _run64(u, params, None, 0.5)
        out = jax.tree.map(np.asarray, out)
    _, o_ref = ref.run(_ref_log(u), params._asdict(), temperature=0.5)
    for key in ("base_vel_b", "innovation_b", "mahalanobis", "weight"):
        assert _rel(getattr(out, key), o_ref[key]) < 1e-10, key


def test_no_bias_state_when_sigma_bias_is_zero(rng):
    u = _random_log(rng, 300)
    with jax.enable_x64(True):
        state0 = estimate.init_state(PARAMS["no_bias"], dtype=jnp.float64)
        assert np.all(np.asarray(state0.cov)[3:, :] == 0) and np.all(
            np.asarray(state0.cov)[:, 3:] == 0
        )
        state, _ = _run64(u, PARAMS["no_bias"])
        assert np.all(np.asarray(state.bias_acc_b) == 0)
        assert np.all(np.asarray(state.cov)[3:, :] == 0)
        # with a bias prior but no random walk, the bias is a constant that gets estimated
        state, _ = _run64(
            u, PARAMS["no_bias"], estimate.init_state(PARAMS["bias"], dtype=jnp.float64)
        )
        assert np.any(np.asarray(state.bias_acc_b) != 0)


def test_float32_close_to_float64(rng):
    """float32 (GPU tuning) vs float64 (runtime): 1e-5 m/s, d to 1e-3 (measured 1e-6, 4e-5)."""
    u = _random_log(rng, 2000, slip_p=0.0)  # no slips: no sample near the gate boundary
    params = PARAMS["bias"]
    with jax.enable_x64(True):
        _, o64 = _run64(u, params)
        u32 = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), u)
        _, o32 = jax.jit(estimate.run)(u32, params)
        assert o32.base_vel_b.dtype == jnp.float32
        o64, o32 = jax.tree.map(np.asarray, (o64, o32))
    np.testing.assert_allclose(o32.weight, o64.weight, rtol=1e-6)  # same gate decisions
    assert np.max(np.abs(o32.base_vel_b - o64.base_vel_b)) < 1e-5
    assert np.max(np.abs(o32.innovation_b - o64.innovation_b)) < 1e-5
    np.testing.assert_allclose(o32.mahalanobis, o64.mahalanobis, rtol=1e-3, atol=1e-3)


def test_soft_tends_to_hard(rng):
    u = _random_log(rng, 500)
    params = PARAMS["lse"]._replace(restore_weight=0.5)
    with jax.enable_x64(True):
        _, hard = _run64(u, params)
        d = np.asarray(hard.mahalanobis)
        stance = np.asarray(u.contact)
        # away from the gate boundary and without ties for the most consistent leg
        assert np.min(np.abs(d - params.gate)[stance]) > 1e-3
        errs = []
        for t in (1.0, 1e-1, 1e-2, 1e-5):
            _, soft = _run64(u, params, None, t)
            errs.append(np.max(np.abs(np.asarray(soft.base_vel_b) - np.asarray(hard.base_vel_b))))
            if t == 1e-5:
                for key in ("weight", "mahalanobis", "innovation_b"):
                    np.testing.assert_allclose(getattr(soft, key), getattr(hard, key), atol=1e-12)
    assert errs[0] > 1e-3 and errs[-1] < 1e-12
    assert all(a >= b for a, b in zip(errs, errs[1:], strict=False))


def test_gradients_soft(rng):
    """check_grads of the soft filter w.r.t. all parameters and the inputs it is tuned through."""
    u = _random_log(rng, 12)
    # contact probabilities inside (0, 1): alpha = 0 is the edge of the domain (a kink)
    u = u._replace(contact=0.05 + 0.9 * rng.random((12, 4)))
    with jax.enable_x64(True):
        u = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), u)
        # gate 2: the soft gate's slope is not saturated on this log's distances
        params = jax.tree.map(jnp.float64, PARAMS["lse"]._replace(gate=2.0))

        @jax.jit
        def loss(p, foot_vel_b, imu_acc_b, contact):
            x = u._replace(foot_vel_b=foot_vel_b, imu_acc_b=imu_acc_b, contact=contact)
            _, out = estimate.run(x, p, None, 1.0)
            speed = estimate.slip_speed(out.innovation_b, x.gravity_b)
            return jnp.sum(out.base_vel_b**2) + jnp.sum(speed) + jnp.sum(out.weight)

        args = (params, u.foot_vel_b, u.imu_acc_b, u.contact)
        g = jax.jit(jax.grad(loss))(*args)
        assert all(np.all(np.isfinite(x)) and np.any(x != 0) for x in jax.tree.leaves(g))
        check_grads(loss, args, order=1, modes=("rev",), eps=1e-6, atol=1e-5, rtol=1e-5)


def test_chunked_run_equals_one_call(rng):
    u = _random_log(rng, 600)
    params = PARAMS["bias"]
    with jax.enable_x64(True):
        _, whole = _run64(u, params)
        first = jax.tree.map(lambda x: x[:250], u)
        second = jax.tree.map(lambda x: x[250:], u)
        state, a = _run64(first, params)
        _, b = _run64(second, params, state)
        for key in estimate.FilterOutput._fields:
            np.testing.assert_array_equal(
                np.concatenate([getattr(a, key), getattr(b, key)]), getattr(whole, key)
            )


def test_inputs_from_log_dt_and_chunks():
    t = np.arange(5) * 1e-3 + 2.0
    shape3, shape43 = np.zeros((2, 5, 3)), np.zeros((2, 5, 4, 3))
    with jax.enable_x64(True):
        u = estimate.inputs_from_log(
            t, shape3, shape3, shape3, shape43, shape43, np.zeros((2, 5, 4))
        )
        assert u.dt.shape == (2, 5)
        np.testing.assert_allclose(u.dt[0], [0, 1e-3, 1e-3, 1e-3, 1e-3], atol=1e-12)
        u = estimate.inputs_from_log(t[2:], *(x[:, 2:] for x in (shape3,) * 3), shape43[:, 2:],
                                     shape43[:, 2:], np.zeros((2, 3, 4)), t_prev=t[1])  # fmt: skip
        np.testing.assert_allclose(u.dt[1], 1e-3, atol=1e-12)


def test_vmap_over_rollouts_equals_loop(rng):
    logs = [_random_log(rng, 200) for _ in range(3)]
    batch = jax.tree.map(lambda *x: np.stack(x), *logs)
    params = PARAMS["bias"]
    with jax.enable_x64(True):
        _, out = jax.jit(jax.vmap(estimate.run, in_axes=(0, None)))(batch, params)
        for i, log in enumerate(logs):
            _, one = _run64(log, params)
            for key in estimate.FilterOutput._fields:
                np.testing.assert_allclose(
                    getattr(out, key)[i], getattr(one, key), rtol=1e-12, atol=1e-14
                )


@pytest.mark.parametrize("name", sorted(PARAMS))
def test_streaming_equals_jax_float64(rng, name):
    params = PARAMS[name]
    u = _random_log(rng, 3000)
    with jax.enable_x64(True):
        state, out = _run64(u, params)
        out = jax.tree.map(np.asarray, out)
    f = StreamingFilter(params)
    log = [tuple(np.asarray(x[k]) for x in u) for k in range(len(u.dt))]
    res = [f.step(*sample) for sample in log]
    for key in estimate.FilterOutput._fields:
        got = np.array([getattr(r, key) for r in res])
        assert got.shape == getattr(out, key).shape
        assert _rel(got, getattr(out, key)) < 1e-12, key
    assert _rel(f.state.cov, state.cov) < 1e-12
    assert _rel(f.state.vel_b, state.vel_b) < 1e-12
    # resumable from a JAX state; nested lists as inputs
    with jax.enable_x64(True):
        state_mid, _ = _run64(jax.tree.map(lambda x: x[:1000], u), params)
    g = StreamingFilter(params, state=state_mid)
    r = [g.step(*(np.asarray(x).tolist() for x in s)) for s in log[1000:1010]]
    np.testing.assert_allclose([x.base_vel_b for x in r], out.base_vel_b[1000:1010], rtol=1e-12)


def test_restoration_keeps_the_most_consistent_stance_leg():
    """All stance feet slip: LSE's rule keeps the least inconsistent one (weight ρ)."""
    n = 3
    z = np.array([[0.5, 0.0, 0.0], [0.0, 0.3, 0.0], [0.0, 0.0, 0.9], [0.0, 0.0, 0.2]])
    u = FilterInputs(
        dt=np.full(n, 1e-3),
        imu_gyro_b=np.zeros((n, 3)),
        imu_acc_b=np.tile([0.0, 0.0, 9.81], (n, 1)),
        gravity_b=np.tile([0.0, 0.0, -1.0], (n, 1)),
        foot_pos_b=np.zeros((n, 4, 3)),
        foot_vel_b=np.broadcast_to(-z, (n, 4, 3)),
        contact=np.broadcast_to([True, True, True, False], (n, 4)),  # RH (0.2) in swing
    )
    state = estimate.init_state(FilterParams(), dtype=jnp.float32)
    state = state._replace(cov=state.cov * 1e-4)  # a confident filter: every foot fails the gate
    run = jax.jit(estimate.run)
    for rho in (1.0, 0.1, 0.0):
        _, out = run(u, FilterParams(restore_weight=rho), state)
        np.testing.assert_allclose(out.weight[0], [0.0, rho, 0.0, 0.0])
        assert np.all(out.mahalanobis[0] > 16.0)
    _, soft = run(u, FilterParams(restore_weight=1.0), state, 0.1)
    np.testing.assert_allclose(soft.weight[0], [0.0, 1.0, 0.0, 0.0], atol=1e-6)


def _synthetic_log(T=3000, dt=1e-3, slip_leg=1):
    """Known motion: a turning, pitching trunk; feet fixed in W but one sliding; noise-free."""
    t = np.arange(T) * dt
    yaw, pitch = 0.3 * np.sin(0.7 * t), 0.05 * np.sin(2.0 * t)
    yaw_d, pitch_d = 0.21 * np.cos(0.7 * t), 0.1 * np.cos(2.0 * t)

    def rot(y, p):
        cy, sy, cp, sp = np.cos(y), np.sin(y), np.cos(p), np.sin(p)
        rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        return rz @ ry

    R = np.stack([rot(y, p) for y, p in zip(yaw, pitch, strict=True)])
    # world angular velocity of Rz(yaw) Ry(pitch): yaw_d z_W + pitch_d (Rz y)
    y_axis = np.stack([-np.sin(yaw), np.cos(yaw), 0 * yaw], -1)
    omega_w = yaw_d[:, None] * np.array([0, 0, 1.0]) + pitch_d[:, None] * y_axis
    omega_b = np.einsum("tji,tj->ti", R, omega_w)
    # base: position p(t), velocity and acceleration in closed form
    vel_w = np.stack([0.3 + 0.1 * np.sin(t), 0.05 * np.cos(1.3 * t), 0.02 * np.sin(3 * t)], -1)
    acc_w = np.stack([0.1 * np.cos(t), -0.065 * np.sin(1.3 * t), 0.06 * np.cos(3 * t)], -1)
    base_w = np.cumsum(vel_w, 0) * dt  # only relative positions matter below
    feet_w = np.array([[0.4, 0.3, -0.6], [0.4, -0.3, -0.6], [-0.4, 0.3, -0.6], [-0.4, -0.3, -0.6]])
    feet_w = np.broadcast_to(feet_w, (T, 4, 3)).copy()
    feet_vel_w = np.zeros((T, 4, 3))
    slipping = (t > 1.0) & (t < 1.6)
    feet_vel_w[slipping, slip_leg] = [0.0, -0.25, 0.0]  # slides along -y_W
    feet_w[:, slip_leg] += np.cumsum(feet_vel_w[:, slip_leg], 0) * dt
    rel_w = feet_w - base_w[:, None]
    pos_b = np.einsum("tji,tlj->tli", R, rel_w)
    # d/dt (R^T rel_w) = R^T (rel_w_dot) - omega_b x pos_b
    vel_b = np.einsum("tji,tlj->tli", R, feet_vel_w - vel_w[:, None]) - np.cross(
        omega_b[:, None], pos_b
    )
    g_w = np.array([0.0, 0.0, -9.81])
    acc_b = np.einsum("tji,tj->ti", R, acc_w - g_w)
    grav_b = np.einsum("tji,j->ti", R, g_w / 9.81)
    # the IMU sample k describes the acceleration that brings v_{k-1} to v_k (Euler)
    inputs = FilterInputs(np.r_[0.0, np.full(T - 1, dt)], omega_b, acc_b, grav_b, pos_b, vel_b,
                          np.ones((T, 4), bool))  # fmt: skip
    truth_b = np.einsum("tji,tj->ti", R, vel_w)
    return inputs, truth_b, R, feet_vel_w, slipping


def test_synthetic_slip_innovation_is_minus_world_foot_velocity():
    u, truth_b, R, feet_vel_w, slipping = _synthetic_log()
    with jax.enable_x64(True):
        state0 = estimate.init_state(FilterParams(), vel_b=truth_b[0], dtype=jnp.float64)
        _, out = _run64(u, FilterParams(), state0)
        out = jax.tree.map(np.asarray, out)
        speed = np.asarray(estimate.slip_speed(out.innovation_b, u.gravity_b))
    # the base velocity follows the truth (Euler integration error only) through the slip
    assert np.max(np.abs(out.base_vel_b - truth_b)) < 2e-3
    # the sliding foot is gated out, its innovation is minus its W velocity in B
    inside = slipping & (np.arange(len(slipping)) > np.argmax(slipping) + 20)
    assert np.all(out.weight[inside, 1] == 0) and np.all(out.weight[inside][:, [0, 2, 3]] == 1)
    expected = -np.einsum("tji,tj->ti", R, feet_vel_w[:, 1])
    np.testing.assert_allclose(out.innovation_b[inside, 1], expected[inside], atol=3e-3)
    np.testing.assert_allclose(speed[inside, 1], 0.25, atol=3e-3)
    assert np.max(speed[~slipping][:, [0, 2, 3]]) < 3e-3 and np.max(speed[~slipping, 1]) < 3e-3


def test_slip_speed_is_horizontal_part():
    g = np.array([0.0, np.sin(0.3), -np.cos(0.3)])  # pitched gravity direction in B
    y = np.array([[1.0, 0.0, 0.0], 2 * g, [0.0, np.cos(0.3), np.sin(0.3)], [0.0, 0.0, 0.0]])
    s = estimate.slip_speed(jnp.asarray(y), jnp.asarray(2 * g))  # any length of gravity_b
    np.testing.assert_allclose(s, [1.0, 0.0, 1.0, 0.0], atol=1e-6)
    grad = jax.grad(lambda x: estimate.slip_speed(x, jnp.asarray(g)).sum())(jnp.zeros((4, 3)))
    assert np.all(np.isfinite(grad))


def test_leg_odometry_mean_of_stance_legs_and_hold():
    z = np.array([[1.0, 0, 0], [3.0, 0, 0], [0, 0, 5.0], [0, 7.0, 0]])
    vel = np.broadcast_to(-z, (4, 4, 3))
    contact = np.array([[0, 0, 0, 0], [1, 1, 0, 0], [0, 0, 0, 0], [0, 0.5, 0, 0.5]], float)
    lo = estimate.leg_odometry(np.zeros((4, 4, 3)), vel, np.zeros((4, 3)), contact)
    np.testing.assert_allclose(lo, [[0, 0, 0], [2, 0, 0], [2, 0, 0], [1.5, 3.5, 0]])


# --- an MJX rollout on uniform ground (no ice): base velocity vs the truth -------------------

SIM_SECONDS = 3.0
SETTLE_S = 0.5


@pytest.fixture(scope="module")
def uniform_rollouts():
    from jaxslip import robots
    from jaxslip.model import scenarios, sensors, simulate

    hyq = robots.load("hyq")
    params = [scenarios.uniform_ground(hyq, g, s, 1.0) for g, s in (("trot", 0.3), ("crawl", 0.05))]
    params = jax.tree.map(lambda *x: jnp.concatenate(x), *params)
    noise = jax.vmap(lambda k: sensors.sample_noise(k, sensors.NoiseLevels()))(
        jax.random.split(jax.random.key(7), 2)
    )
    params = params._replace(noise=noise)  # realistic sensor noise and biases
    keys = scenarios.sim_keys(0, np.arange(2))
    n = int(SIM_SECONDS * 1000)
    return simulate.simulate_batch(hyq, simulate.make_model(hyq), params, keys, n, chunk_steps=n)


@pytest.mark.slow
def test_base_velocity_tracks_truth_on_uniform_ground(uniform_rollouts):
    """Estimated contact, noisy sensors: horizontal RMSE < 0.015 m/s, no worse than odometry.

    Measured (2 rollouts, 0.5-3 s, CI 2026-12-15): filter 0.0091 (trot 0.3 m/s) and
    0.0072 m/s (crawl), plain leg odometry 0.0087 and 0.0086. Without slips odometry is
    about as good: the filter must stay within 20 % of it here; its 10x margin is on ice
    (test_demo, experiments/results/gpu_estimator).
    """
    from jaxslip import robots, rotations
    from jaxslip.model import contact as contact_model

    hyq = robots.load("hyq")
    d = uniform_rollouts
    # no ice: only touchdown impacts are labelled (README: < 0.5 % of trot contact)
    assert d["valid"].all() and d["slip_label"][d["contact_true"]].mean() < 0.01
    estimate_contact = jax.jit(contact_model.estimate_contact, static_argnums=0)
    _, alpha = estimate_contact(hyq, d["q"], d["qd"], d["tau"], d["gravity_b"])
    with jax.enable_x64(True):
        keys = ("imu_gyro_b", "imu_acc_b", "gravity_b", "foot_pos_b", "foot_vel_b")
        u = estimate.inputs_from_log(d["t"], *(d[k] for k in keys), alpha, dtype=jnp.float64)
        _, out = jax.vmap(_run64, in_axes=(0, None))(u, FilterParams())
        lo = jax.vmap(estimate.leg_odometry)(u.foot_pos_b, u.foot_vel_b, u.imu_gyro_b, u.contact)
        rot = np.asarray(rotations.quat_to_mat(np.asarray(d["base_quat_w"], np.float64)))
    truth = d["base_vel_w"][..., :2]
    k0 = int(SETTLE_S * 1000)
    rmse = {}
    for name, est_b in (("filter", out.base_vel_b), ("odometry", lo)):
        err = np.einsum("ntij,ntj->nti", rot, np.asarray(est_b))[..., :2] - truth
        rmse[name] = np.sqrt(np.mean(np.sum(err[:, k0:] ** 2, -1), axis=1))
        print(f"{name} horizontal RMSE trot, crawl [m/s]: {rmse[name]}")
    assert np.all(rmse["filter"] < 0.015)
    assert np.all(rmse["filter"] < 1.2 * rmse["odometry"])
    # a walking robot: the trot moves at >= 0.15 m/s in the last second
    assert np.linalg.norm(truth[0, -1000:].mean(0)) > 0.15


def test_no_lapack_in_the_compiled_filter(rng):
    """Closed-form 3x3 inverses only: jaxlib's batched LAPACK kernels deadlocked 2-core CPUs."""
    batch = jax.tree.map(lambda *x: np.stack(x), *[_random_log(rng, 8) for _ in range(2)])
    for temperature in (None, 0.5):
        fn = jax.jit(jax.vmap(lambda u, p, t=temperature: estimate.run(u, p, None, t), (0, None)))
        hlo = fn.lower(batch, FilterParams(sigma_bias=0.01)).compile().as_text()
        assert re.findall(r'custom_call_target="([^"]*)"', hlo) == []
