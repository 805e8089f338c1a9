"""Contact estimation from torques (SPEC §3) against C MuJoCo.

Oracles: ``qfrc_bias`` of the fixed-trunk model (bias torques), known foot
forces pushed through J^T (the solve) — both for every shipped robot —, and a
PD-controlled HyQ standing on four and on three feet in C MuJoCo (GRFs from
``mj_contactForce``, true contact). Run with ``-s`` to see the measured errors.
"""

import functools

import _standing
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxslip import robots
from jaxslip.model import contact

HYQ = robots.load("hyq")
WEIGHT_N = 86.774 * 9.81
F_MIN_N = 50.0

_bias_fn = jax.jit(contact.leg_bias_torques, static_argnums=0)
_estimate_fn = jax.jit(contact.estimate_contact, static_argnums=0)


def _bias(*args, robot=HYQ):
    return _bias_fn(robot, *args)


def _estimate(*args, robot=HYQ):
    return _estimate_fn(robot, *args)


@pytest.fixture(scope="module", params=robots.shipped())
def robot(request):
    return robots.load(request.param)


def _random_state(rng, n, robot=HYQ):
    q = rng.uniform(robot.joint_lower, robot.joint_upper, (n, 12))
    qd = rng.normal(0.0, 5.0, (n, 12))
    g = rng.normal(size=(n, 3))
    return q, qd, g / np.linalg.norm(g, axis=-1, keepdims=True)


def _quat_to_mat(quat):
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


@functools.cache
def _fixed_trunk_model(robot=HYQ):
    """The robot's model without the free joint: the trunk is welded, level, so B = W axes.

    Returns the model and, per jaxslip joint, its index into qpos (= qvel) there.
    """
    spec = mujoco.MjSpec.from_string(robot.mjcf)
    free = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_FREE]
    assert len(free) == 1
    spec.delete(free[0])
    model = spec.compile()
    assert model.nq == model.nv
    index = [model.jnt_qposadr[model.joint(n).id] for n in robot.joint_names]
    return model, np.asarray(index)


def _site_jacobians(q, robot=HYQ):
    """MuJoCo's foot Jacobians (n, 4, 3, 3) in B for joint angles q (n, 12)."""
    model, index = _fixed_trunk_model(robot)
    data = mujoco.MjData(model)
    jacp = np.zeros((3, model.nv))
    out = np.empty((len(q), 4, 3, 3))
    for k, qk in enumerate(q):
        data.qpos[index] = qk
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for i, site in enumerate(robot.foot_sites):
            mujoco.mj_jacSite(model, data, jacp, None, model.site(site).id)
            out[k, i] = jacp[:, index[3 * i : 3 * i + 3]]
    return out


def _joint_torques(jac, force):
    """J^T F per leg: jac (n, 4, 3, 3), force (n, 4, 3) -> (n, 12)."""
    return np.einsum("nlij,nli->nlj", jac, force).reshape(len(jac), 12)


# --- bias torques ---------------------------------------------------------------------------


def test_gravity_magnitude_is_models(robot):
    assert robot.gravity_mps2 == pytest.approx(9.81)
    np.testing.assert_allclose(robot.mj_model().opt.gravity, [0.0, 0.0, -9.81])


def test_bias_torques_match_mujoco_fixed_trunk(rng, robot):
    """h(q, qd, g_b) == qfrc_bias of the model without the free joint, any gravity direction."""
    model, index = _fixed_trunk_model(robot)
    data = mujoco.MjData(model)
    q, qd, g = _random_state(rng, 64, robot)
    g[0] = (0.0, 0.0, -1.0)
    ref = np.empty((64, 12))
    for k in range(64):
        model.opt.gravity[:] = 9.81 * g[k]
        data.qpos[index], data.qvel[index] = q[k], qd[k]
        mujoco.mj_forward(model, data)
        # joint damping and friction loss are passive forces, not part of h
        ref[k] = data.qfrc_bias[index]
    with jax.enable_x64(True):
        h = np.asarray(_bias(q, qd, g, robot=robot))
    err = np.abs(h - ref).max()
    print(f"\nbias torques vs MuJoCo (fixed trunk, float64): max |dh| = {err:.1e} Nm")
    assert h.dtype == np.float64
    np.testing.assert_allclose(h, ref, rtol=0, atol=1e-9)


def test_bias_torques_match_floating_base_at_rest(rng):
    """With zero trunk velocity, the legs' rows of the full model's qfrc_bias are h.

    (With trunk velocity they are not: h deliberately leaves it out.) Gravity
    direction in B comes from the trunk orientation.
    """
    model = HYQ.mj_model()
    data = mujoco.MjData(model)
    q, qd, _ = _random_state(rng, 64)
    quat = rng.normal(size=(64, 4))
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    ref, g_b = np.empty((64, 12)), np.empty((64, 3))
    for k in range(64):
        data.qpos[3:7], data.qpos[7:] = quat[k], q[k]
        data.qvel[:6], data.qvel[6:] = 0.0, qd[k]
        mujoco.mj_forward(model, data)
        ref[k] = data.qfrc_bias[6:]
        g_b[k] = _quat_to_mat(quat[k]).T @ np.array([0.0, 0.0, -1.0])
    with jax.enable_x64(True):
        h = np.asarray(_bias(q, qd, g_b))
    np.testing.assert_allclose(h, ref, rtol=0, atol=1e-9)


@jax.jit
def _grad_of_sum(q, qd, tau):
    return jax.grad(lambda t: contact.estimate_grf(HYQ, q, qd, t).sum())(tau)


# --- the solve --------------------------------------------------------------------------------


def test_grf_recovers_known_foot_forces(rng, robot):
    """tau = h - J^T F  =>  estimate_grf returns F (J from MuJoCo's mj_jacSite).

    Random poses within the limits include near-singular ones (foot near the
    HAA axis, sigma_min(J) down to ~1e-5 m/rad). gravity_b=None is level ground.
    """
    q, qd, _ = _random_state(rng, 64, robot)
    level = np.tile([0.0, 0.0, -1.0], (64, 1))
    force = rng.normal(0.0, 300.0, (64, 4, 3))
    jac = _site_jacobians(q, robot)
    regular = np.linalg.svd(jac, compute_uv=False)[..., 2] > 0.01
    assert regular.mean() > 0.9
    with jax.enable_x64(True):
        tau = np.asarray(_bias(q, qd, level, robot=robot)) - _joint_torques(jac, force)
        est, alpha = (np.asarray(x) for x in _estimate(q, qd, tau, None, F_MIN_N, robot=robot))
    np.testing.assert_allclose(est[regular], force[regular], rtol=0, atol=1e-8)
    np.testing.assert_array_equal(alpha, np.linalg.norm(est, axis=-1) > F_MIN_N)
    np.testing.assert_array_equal(alpha[regular], np.linalg.norm(force, axis=-1)[regular] > F_MIN_N)


def test_grf_is_finite_at_a_singular_jacobian(rng):
    """Straight knees (KFE = 0, outside the limits) make J rank 2: no inf/NaN.

    The force along the leg is unobservable and comes back as ~0; the
    observable part is recovered.
    """
    q, qd, _ = _random_state(rng, 64)
    q[:, 2::3] = 0.0
    level = np.tile([0.0, 0.0, -1.0], (64, 1))
    jac = _site_jacobians(q)
    _, s, vt = np.linalg.svd(np.swapaxes(jac, -1, -2))  # J^T = U S V^T, null of J^T: vt[2]
    assert np.all(s[..., 2] < 1e-12)
    force = rng.normal(0.0, 300.0, (64, 4, 3))
    along = vt[..., 2, :]
    observable = force - np.sum(force * along, -1, keepdims=True) * along
    with jax.enable_x64(True):
        tau = np.asarray(_bias(q, qd, level)) - _joint_torques(jac, force)
        est, _ = _estimate(q, qd, tau)
        noise, _ = _estimate(q, qd, rng.normal(0.0, 50.0, (64, 12)))
        grad = _grad_of_sum(q[0], qd[0], tau[0])
    assert np.all(np.isfinite(est)) and np.all(np.isfinite(noise)) and np.all(np.isfinite(grad))
    np.testing.assert_allclose(est, observable, rtol=0, atol=1e-3)
    # A residual outside the range of J^T cannot be a foot force: it maps to a bounded one.
    assert np.abs(noise).max() < 1e4


def test_shapes_and_broadcasting():
    q = np.zeros((2, 3, 12))
    for g in (None, np.zeros(3), np.zeros((3, 3)), np.zeros((2, 3, 3))):
        force, alpha = jax.eval_shape(functools.partial(contact.estimate_contact, HYQ), q, q, q, g)
        assert force.shape == (2, 3, 4, 3) and alpha.shape == (2, 3, 4)
        assert force.dtype == jnp.float32 and alpha.dtype == bool
        bias = functools.partial(contact.leg_bias_torques, HYQ)
        assert jax.eval_shape(bias, q, q, g).shape == (2, 3, 12)
    grf = functools.partial(contact.estimate_grf, HYQ)
    assert jax.eval_shape(grf, q[0, 0], q[0, 0], q[0, 0]).shape == (4, 3)
    assert jax.eval_shape(grf, q[0], q[0, 0], q[0, 0]).shape == (3, 4, 3)
    with jax.enable_x64(True):
        assert jax.eval_shape(grf, q, q, q).dtype == jnp.float64


# --- standing in C MuJoCo ---------------------------------------------------------------------


@jax.jit
def _budget(log):
    """h, estimate_contact, and the force error J^-T a of each neglected torque a.

    estimate_grf is linear in tau - h, so the force error of a torque a is
    estimate_grf(q, qd, h - a). Leg rows of the simulator's dynamics:
    M qacc + bias_full = tau + passive + constraint + solver residual (nonzero
    where the 4 solver iterations do not converge), so
    F_est = J^-T (constraint - (bias_full - h) - M qacc + passive + residual).
    The contact force acts through constraint = J_c^T F_true, with J_c the
    Jacobian at the contact point, one foot radius below the foot site.
    """
    q, qd, tau, g = log["q"], log["qd"], log["tau"], log["gravity_b"]
    h = contact.leg_bias_torques(HYQ, q, qd, g)
    force, alpha = contact.estimate_contact(HYQ, q, qd, tau, g, F_MIN_N)
    residual = log["inertial"] + log["bias_full"] - tau - log["passive"] - log["constraint"]
    torques = jnp.stack(
        [-(log["bias_full"] - h), -log["inertial"], log["passive"], residual, log["constraint"]]
    )
    errors = jax.vmap(lambda a: contact.estimate_grf(HYQ, q, qd, h - a, g))(torques)
    return h, force, alpha, errors, residual


_TERMS = (
    "trunk velocity (bias_full - h)",
    "accelerations (M qacc)",
    "joint damping (qfrc_passive)",
    "solver residual",
)


@functools.cache
def _standing_runs():
    """Both rollouts, and the estimator applied to them in float64 (one compile)."""
    runs = {
        "four feet": _standing.rollout(_standing.four_leg_schedule, 2.0),
        "three feet": _standing.rollout(_standing.three_leg_schedule(), 3.0),
    }
    keys = "q qd tau gravity_b bias_full inertial passive constraint".split()
    log = {k: np.concatenate([r[k] for r in runs.values()]) for k in keys}
    with jax.enable_x64(True):
        h, force, alpha, errors, residual = (np.asarray(x) for x in _budget(log))
    start = 0
    for run in runs.values():
        sel = slice(start, start + len(run["t"]))
        start += len(run["t"])
        run["h"], run["force_est"], run["alpha"] = h[sel], force[sel], alpha[sel]
        run["terms"] = dict(zip(_TERMS, errors[:-1, sel], strict=True))
        run["force_site"] = errors[-1, sel]  # the contact force moved to the foot site
        run["solver_residual"] = residual[sel]
    return runs


def _stats(err):
    return f"rms {np.sqrt(np.mean(err**2)):6.2f} N, max {err.max():6.2f} N"


def _phases(name):
    if name == "four feet":
        return {"touchdown 0-0.2 s": (0.0, 0.2), "standing 0.2-2 s": (0.2, 2.0)}
    return {
        "touchdown 0-0.2 s": (0.0, 0.2),
        "4 feet + shift 0.2-1.3 s": (0.2, 1.3),
        "unload+lift LF 1.3-1.65 s": (1.3, 1.65),
        "3 feet 1.65-3 s": (1.65, 3.0),
    }


@pytest.mark.parametrize("name", ["four feet", "three feet"])
def test_standing_log_is_consistent(name):
    """Solver residual small; total vertical GRF ~ weight once settled."""
    log = _standing_runs()[name]
    res = np.abs(log["solver_residual"]).max(axis=1)
    print(
        f"\n{name}: solver residual > 1e-6 Nm on {np.sum(res > 1e-6)} steps, max {res.max():.2e} Nm"
    )
    assert np.mean(res > 1e-6) < 0.05 and res.max() < 0.5
    t = log["t"] > 0.2
    total_z = np.einsum("tlk,tk->t", log["force_b"], -log["gravity_b"])[t]
    assert np.all(np.abs(total_z - WEIGHT_N) < (0.05 if name == "four feet" else 0.4) * WEIGHT_N)


@pytest.mark.parametrize("name", ["four feet", "three feet"])
def test_standing_grf_error(name):
    """Estimated vs simulated GRF on stance feet; prints the error budget."""
    log = _standing_runs()[name]
    stance, t = log["contact"], log["t"]
    err = np.linalg.norm(log["force_est"] - log["force_b"], axis=-1)
    lines = [f"\n{name}: ||F_est - F_true|| on stance feet (weight {WEIGHT_N:.0f} N)"]
    lines.append(f"  {'all stance':28s} {_stats(err[stance])}")
    for phase, (lo, hi) in _phases(name).items():
        sel = ((t >= lo) & (t < hi))[:, None] & stance
        lines.append(f"  {phase:28s} {_stats(err[sel])}")
    swing = ~stance & (t > 0.2)[:, None]
    if swing.any():
        swing_max = np.linalg.norm(log["force_est"], axis=-1)[swing].max()
        lines.append(f"  swing feet: ||F_est|| max {swing_max:.2f} N")
    lines.append("  error terms, ||J^-T a|| on stance feet:")
    for term, force in log["terms"].items():
        lines.append(f"    {term:34s} {_stats(np.linalg.norm(force, axis=-1)[stance])}")
    offset = np.linalg.norm(log["force_site"] - log["force_b"], axis=-1)
    lines.append(f"    {'contact point != foot site':34s} {_stats(offset[stance])}")
    acc = np.abs(log["base_acc"][t > 0.2]).max(axis=0)
    lines.append(f"  max |trunk acc| after 0.2 s: lin {acc[:3].round(2)} m/s^2")
    lines.append(f"                               ang {acc[3:].round(2)} rad/s^2")
    print("\n".join(lines))

    # The terms add up to the whole error.
    total = sum(log["terms"].values()) + log["force_site"] - log["force_b"]
    np.testing.assert_allclose(log["force_est"] - log["force_b"], total, rtol=0, atol=1e-6)
    steady = stance & (t > (0.2 if name == "four feet" else 1.65))[:, None]
    assert np.sqrt(np.mean(err[steady] ** 2)) < 1.0
    assert err[steady].max() < 3.0
    assert err[stance].max() < 0.05 * WEIGHT_N


@pytest.mark.parametrize("name", ["four feet", "three feet"])
def test_standing_contact_status(name):
    """alpha = ||F_est|| > F_min matches true contact (normal force > 1 N)."""
    log = _standing_runs()[name]
    alpha, truth = log["alpha"], log["contact"]
    agree = alpha == truth
    by_force = alpha == (np.linalg.norm(log["force_b"], axis=-1) > F_MIN_N)
    print(
        f"\n{name}: alpha agrees with true contact on {100 * agree.mean():.2f} % of leg-steps, "
        f"per leg {np.round(100 * agree.mean(axis=0), 2)} %; "
        f"with ||F_true|| > F_min on {100 * by_force.mean():.2f} %"
    )
    if name == "three feet":
        assert not truth[log["t"] > 1.65, 0].any()  # LF is really in the air
        assert truth[log["t"] > 1.65, 1:].all()
    assert agree.mean() >= 0.99
    assert agree.mean(axis=0).min() >= 0.985  # LF lift-off: 1 N < F_true < F_min for ~30 ms
    assert by_force.mean() >= 0.998


# --- float32 --------------------------------------------------------------------------------


def test_float32_jit_and_vmap_close_to_float64():
    """The three-feet log in float32, batch (2, 1500), batched and one sample at a time."""
    log = _standing_runs()["three feet"]
    args = [log[k].astype(np.float32).reshape(2, 1500, -1) for k in ("q", "qd", "tau", "gravity_b")]
    force32, alpha32 = _estimate(*args)
    assert force32.shape == (2, 1500, 4, 3) and force32.dtype == jnp.float32
    force32, alpha32 = np.asarray(force32).reshape(3000, 4, 3), np.asarray(alpha32).reshape(3000, 4)
    err = np.linalg.norm(force32.astype(np.float64) - log["force_est"], axis=-1)
    print(
        f"\nfloat32 vs float64: max ||dF|| {err.max():.2e} N "
        f"({err.max() / WEIGHT_N:.1e} of weight), "
        f"alpha differs on {(alpha32 != log['alpha']).sum()} leg-steps"
    )
    assert err.max() < 0.05
    force_norm = np.linalg.norm(log["force_est"], axis=-1)
    near = np.abs(force_norm - F_MIN_N) < 0.05
    np.testing.assert_array_equal(alpha32[~near], log["alpha"][~near])
    # vmap of the unbatched function gives the batched result.
    one = jax.jit(jax.vmap(jax.vmap(functools.partial(contact.estimate_contact, HYQ))))
    force_1, _ = one(*args)
    np.testing.assert_allclose(np.asarray(force_1).reshape(3000, 4, 3), force32, rtol=0, atol=1e-3)
