"""Contact estimation from joint torques (SPEC §3, thesis eq. 4.2.7-4.2.8).

Two estimates: the thesis's quasi-static one (``estimate_contact``, zero joint
accelerations, ||F|| > F_min; configs before 2026-12-23), below, and the
dynamic one (``dynamic_contact``: q̈ from q̇ through the leg's RNEA with the
joints' armature, damping and friction, a learnt torque bias, foot height and
hysteresis; section "dynamic estimate"), which holds in fast swing.

With the joint accelerations set to zero and the only external force on a leg
being the ground reaction force (GRF) on its foot, the actuated rows of the
equations of motion (thesis eq. 3.2.1) give, per leg i,

    tau_i = h_i(q, qd) - J_i(q_i)^T F_i   =>   F_i = -(J_i^T)^{-1} (tau_i - h_i),

where F_i is the force the ground exerts on foot i, in B [N], J_i the foot
Jacobian in B (the same as ``kinematics.leg_jacobian``) and h_i the leg's gravity,
Coriolis and centrifugal joint torques. A log carries no base velocity or
acceleration, so h_i is computed with the trunk held fixed (B treated as
inertial) and gravity given by its direction in B; trunk accelerations are the
estimate's main error (quantified in ``tests/test_contact.py``).

All functions are pure, jit- and vmap-able, and accept any leading batch
shape. Constants are cast to the dtype of ``q``.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxslip.model.kinematics import solve3
from jaxslip.model.leg_dynamics import chain_arrays, leg_terms
from jaxslip.robots.robot import Robot

__all__ = [
    "ContactParams",
    "StreamingContact",
    "default_contact_params",
    "dynamic_contact",
    "estimate_contact",
    "estimate_grf",
    "estimate_log",
    "gate_ratio",
    "leg_bias_torques",
]

#: Gravity direction in B on level ground with the trunk level.
GRAVITY_DIRECTION_LEVEL = (0.0, 0.0, -1.0)

#: |det J| / ||J||_F^3 below which J counts as singular (see ``estimate_grf``; the C++
#: export's ``grf_rcond``); about sigma_min(J) < 1 mm/rad for HyQ's legs (0.1 % of random
#: poses within the limits).
GRF_RCOND = 1e-3


def _prepare(robot: Robot, q, qd, gravity_b):
    """Casts inputs to q's dtype, broadcasts them and flattens the batch."""
    q = jnp.asarray(q)
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(jnp.float32)
    qd = jnp.asarray(qd, q.dtype)
    if gravity_b is None:
        gravity_b = GRAVITY_DIRECTION_LEVEL
    g = jnp.asarray(gravity_b, q.dtype) * jnp.asarray(robot.gravity_mps2, q.dtype)
    batch = jnp.broadcast_shapes(q.shape[:-1], qd.shape[:-1], g.shape[:-1])
    q = jnp.broadcast_to(q, batch + (12,)).reshape(-1, 4, 3)
    qd = jnp.broadcast_to(qd, batch + (12,)).reshape(-1, 4, 3)
    g = jnp.broadcast_to(g, batch + (3,)).reshape(-1, 3)
    return q, qd, g, batch


def _all_leg_terms(robot: Robot, q, qd, g):
    """(N, 4, 3) h and (N, 4, 3, 3) J for flat inputs q, qd (N, 4, 3), g (N, 3)."""
    per_leg = jax.vmap(leg_terms, in_axes=(0, 0, None, 0))
    bias, jac, _ = jax.vmap(per_leg, in_axes=(0, 0, 0, None))(
        q, qd, g, chain_arrays(robot, q.dtype)
    )
    return bias, jac


def leg_bias_torques(
    robot: Robot, q: jax.Array, qd: jax.Array, gravity_b: jax.Array | None = None
) -> jax.Array:
    """Legs' gravity, Coriolis and centrifugal joint torques h(q, qd).

    The torques that hold every leg at zero joint acceleration with the trunk
    fixed in an inertial frame and gravity along ``gravity_b``, computed by a
    recursive Newton-Euler pass over each leg's 3-link chain (``robot.chain``,
    i.e. the MJCF's masses, COMs and inertias). This is h_i of thesis
    eq. 4.2.7; it equals C MuJoCo's ``qfrc_bias`` of the fixed-trunk model
    (joint damping is a passive force, not part of h).

    Args:
      robot: the robot (static).
      q: (..., 12) joint angles [rad], legs LF, RF, LH, RH x HAA, HFE, KFE.
      qd: (..., 12) joint velocities [rad/s].
      gravity_b: (..., 3) unit gravity direction in B (broadcast against the
        batch); None means level ground, (0, 0, -1). Scaled by ||g|| of the
        robot's model (``robot.gravity_mps2``).

    Returns:
      (..., 12) h [Nm], same order as q; dtype of q.
    """
    q, qd, g, batch = _prepare(robot, q, qd, gravity_b)
    bias, _ = _all_leg_terms(robot, q, qd, g)
    return bias.reshape(batch + (12,))


def _solve_grf(jac: jax.Array, residual: jax.Array) -> jax.Array:
    """F = -(J^T)^{-1} r for one leg; jac (3, 3), residual (3,). See ``estimate_grf``."""
    eye = jnp.eye(3, dtype=jac.dtype)
    norm2 = jnp.sum(jac * jac)
    det = jnp.dot(jac[0], jnp.cross(jac[1], jac[2]))  # no LAPACK (see kinematics.solve3)
    regular = jnp.abs(det) > GRF_RCOND * norm2**1.5
    # Solve with a harmless matrix where J is near-singular, so that neither the
    # value nor the gradient of the branch not taken is inf/NaN.
    safe = jnp.where(regular, jac, jnp.sqrt(norm2 / 3.0) * eye)
    exact = solve3(safe.T, residual)
    damping = jnp.sqrt(jnp.finfo(jac.dtype).eps) * norm2
    damped = solve3(jac @ jac.T + damping * eye, jac @ residual)
    return -jnp.where(regular, exact, damped)


def estimate_grf(
    robot: Robot, q: jax.Array, qd: jax.Array, tau: jax.Array, gravity_b: jax.Array | None = None
) -> jax.Array:
    """Ground reaction forces on the feet estimated from joint torques.

    Thesis eq. 4.2.7 with zero joint accelerations and the trunk treated as
    fixed: F_i = -(J_i(q_i)^T)^{-1} (tau_i - h_i(q, qd)).

    J_i^T F_i = -(tau_i - h_i) is solved in closed form (``kinematics.solve3``), exact
    to rounding. J_i is singular only when the foot lies on the HAA axis (leg
    folded up to trunk height: within the joint limits, never in stance), where
    the force along one direction produces no torque and cannot be observed.
    Where |det J_i| < 1e-3 ||J_i||_F^3 (sigma_min(J_i) below ~1 mm/rad; 0.21 at
    HyQ's nominal pose) the damped least squares
    F_i = -(J_i J_i^T + lambda^2 I)^{-1} J_i (tau_i - h_i),
    lambda^2 = sqrt(eps) ||J_i||_F^2, is returned instead: finite, the
    observable components kept, ~no force along the unobservable direction.
    Values and gradients stay finite everywhere.

    Args:
      robot: the robot (static).
      q: (..., 12) joint angles [rad], legs LF, RF, LH, RH x HAA, HFE, KFE.
      qd: (..., 12) joint velocities [rad/s].
      tau: (..., 12) measured joint torques [Nm].
      gravity_b: (..., 3) unit gravity direction in B; None means level
        ground, (0, 0, -1).

    Returns:
      (..., 4, 3) F_i, force exerted by the ground on foot i, in B [N].
    """
    tau = jnp.asarray(tau)
    batch = jnp.broadcast_shapes(jnp.shape(q)[:-1], jnp.shape(qd)[:-1], tau.shape[:-1])
    if gravity_b is not None:
        batch = jnp.broadcast_shapes(batch, jnp.shape(gravity_b)[:-1])
    q = jnp.broadcast_to(q, batch + (12,))  # so that every input has the full batch
    q, qd, g, _ = _prepare(robot, q, qd, gravity_b)
    tau = jnp.broadcast_to(tau.astype(q.dtype), batch + (12,)).reshape(-1, 4, 3)
    bias, jac = _all_leg_terms(robot, q, qd, g)
    force = jax.vmap(jax.vmap(_solve_grf))(jac, tau - bias)
    return force.reshape(batch + (4, 3))


def estimate_contact(
    robot: Robot,
    q: jax.Array,
    qd: jax.Array,
    tau: jax.Array,
    gravity_b: jax.Array | None = None,
    f_min: float | None = None,
) -> tuple[jax.Array, jax.Array]:
    """Estimated GRFs and contact status from joint torques.

    Thesis eq. 4.2.7-4.2.8: alpha_i = ||F_i|| > F_min.

    Args:
      robot: the robot (static).
      q: (..., 12) joint angles [rad], legs LF, RF, LH, RH x HAA, HFE, KFE.
      qd: (..., 12) joint velocities [rad/s].
      tau: (..., 12) measured joint torques [Nm].
      gravity_b: (..., 3) unit gravity direction in B; None means level
        ground, (0, 0, -1).
      f_min: contact force threshold F_min [N] (config ``contact_f_min``); None:
        the robot's default (``robot.defaults.contact_f_min_n``, from its weight).

    Returns:
      (force_b, contact): force_b (..., 4, 3) estimated ground reaction force
      on each foot in B [N] (``estimate_grf``); contact (..., 4) bool, alpha_i.
    """
    if f_min is None:
        f_min = robot.defaults.contact_f_min_n
    force_b = estimate_grf(robot, q, qd, tau, gravity_b)
    contact = jnp.linalg.norm(force_b, axis=-1) > f_min
    return force_b, contact


def force_ratio(force_b, f_min: float):
    """The ratio ||F|| / F_min of estimated GRFs (the estimator's flag gate, SPEC §3).

    The readers' ``contact_force_ratio``: the contact estimate is ||F|| > F_min,
    so r > 1 is contact and r in (φ, 1] a foot that carries less than F_min
    (``jaxslip.detect.estimator.flag_gate``).

    Args:
      force_b: (..., 4, 3) estimated ground reaction forces [N] (``estimate_grf``):
        numpy (a log on the host) or a JAX array (the dataset's chunks, on the device).
      f_min: F_min [N] of the contact estimate.

    Returns:
      (..., 4): float64 numpy for numpy forces; a JAX array of the forces' dtype for JAX ones.
    """
    if isinstance(force_b, jax.Array):  # traced or on a device: stays there
        return jnp.linalg.norm(force_b, axis=-1) / f_min
    return np.linalg.norm(np.asarray(force_b, np.float64), axis=-1) / float(f_min)


# ----------------------------------------------------------------------------- dynamic estimate


class ContactParams(NamedTuple):
    """Parameters of the dynamic contact estimate (``dynamic_contact``; SPEC §3).

    Attributes:
      f_on_n: normal force above which a foot in swing touches down [N].
      f_off_n: normal force below which a foot in stance lifts off [N] (hysteresis,
        <= f_on_n).
      height_max_m: a foot higher than this above where it last stood is in swing,
        whatever its force reads [m].
      cutoff_hz: cut-off of the first-order low-pass of the residual joint torques
        (the joint accelerations' noise) [Hz].
      bias_time_s: time constant of the joint-torque bias learnt while a leg is
        confidently in swing [s].
      f_learn_n: a leg learns its torque bias while its normal force reads below
        this, or while its foot is above ``height_max_m`` [N].
      planned_gain: with the gait's planned stance in the log, the touch-down
        force ``f_on_n`` is multiplied by this during planned swing (>= 1; an
        early touch-down still counts when its force is clear).
    """

    f_on_n: jax.Array
    f_off_n: jax.Array
    height_max_m: jax.Array
    cutoff_hz: jax.Array
    bias_time_s: jax.Array
    f_learn_n: jax.Array
    planned_gain: jax.Array


#: Speed [rad/s] over which the joints' dry friction turns from -f to +f (tanh).
FRICTION_SPEED_RADPS = 0.05
#: Time constant [s] with which a foot's stance height follows it while in contact.
STANCE_HEIGHT_TIME_S = 0.05
#: ``ContactParams`` fields in order, for configs.
CONTACT_FIELDS = ContactParams._fields


def default_contact_params(robot: Robot) -> ContactParams:
    """Defaults from the robot's weight per foot and leg length (SPEC §13).

    Chosen on HyQ and Go1 ``random`` rollouts (2026-12-23, grid over the
    fields; ``experiments/contact_study.py``): touch-down at 20 % of the weight
    per foot, lift-off at 5 %, swing above 2.5 % of the leg length, residuals
    filtered at 100 Hz, the torque bias learnt over 0.3 s below 10 % of the weight.
    """
    weight_foot = robot.mass_kg * robot.gravity_mps2 / 4.0
    return ContactParams(
        f_on_n=0.20 * weight_foot,
        f_off_n=0.05 * weight_foot,
        height_max_m=0.025 * robot.leg_length_m,
        cutoff_hz=100.0,
        bias_time_s=0.3,
        f_learn_n=0.10 * weight_foot,
        planned_gain=3.0,
    )


class ContactState(NamedTuple):
    """The dynamic contact estimate's carry over samples (one log)."""

    t: jax.Array  # () last sample's time [s]
    qd: jax.Array  # (12,) last joint velocities [rad/s]
    residual: jax.Array  # (12,) low-passed residual joint torques [Nm]
    bias: jax.Array  # (12,) learnt joint-torque bias [Nm]
    stance_z: jax.Array  # (4,) each foot's height along -g where it last stood [m]
    contact: jax.Array  # (4,) the estimate (float: 0/1, or soft in (0, 1))


def _passive(robot: Robot, qd, qdd, dtype):
    """Armature, viscous damping and dry friction torques of the joints (SPEC §3)."""
    terms = (robot.joint_armature, robot.joint_damping, robot.joint_frictionloss)
    arm, damp, fric = (jnp.asarray(np.nan_to_num(x), dtype) for x in terms)
    return arm * qdd + damp * qd + fric * jnp.tanh(qd / FRICTION_SPEED_RADPS)


def _leg_dynamics(robot: Robot, q, qd, qdd, g):
    """Per leg (4, 3) M qdd + h, (4, 3, 3) J and (4, 3) x_f^b at one sample (12,) inputs."""
    per_leg = jax.vmap(leg_terms, in_axes=(0, 0, None, 0, 0))
    return per_leg(
        q.reshape(4, 3), qd.reshape(4, 3), g, chain_arrays(robot, q.dtype), qdd.reshape(4, 3)
    )


def _lowpass_gain(dt, cutoff_hz):
    """A = dt / (RC + dt), RC = 1 / (2 pi f_c) (SPEC §10's filter)."""
    return dt / (1.0 / (2.0 * jnp.pi * cutoff_hz) + dt)


def _greater(a, b, scale, temperature):
    """[a > b] (hard) or sigma((a - b) / (T scale)) (soft), as float."""
    if temperature is None:
        return (a > b).astype(jnp.result_type(a, float))
    return jax.nn.sigmoid((a - b) / (temperature * scale))


def contact_step(robot: Robot, params: ContactParams, state: ContactState, sample: dict,
                 temperature=None):  # fmt: skip
    """One sample of the dynamic contact estimate (SPEC §3); see ``dynamic_contact``.

    Returns:
      (new state, (contact (4,), normal force (4,) [N], foot height (4,) [m])).
    """
    t, q, qd, tau, gravity_b = (sample[k] for k in ("t", "q", "qd", "tau", "gravity_b"))
    dtype = q.dtype
    dt = t - state.t
    qdd = (qd - state.qd) / jnp.where(dt > 0, dt, 1.0)
    g = gravity_b * jnp.asarray(robot.gravity_mps2, dtype)
    tau_model, jac, foot = _leg_dynamics(robot, q, qd, qdd, g)
    residual = tau - tau_model.reshape(12) - _passive(robot, qd, qdd, dtype)
    residual = state.residual + _lowpass_gain(dt, params.cutoff_hz) * (residual - state.residual)
    force = jax.vmap(_solve_grf)(jac, (residual - state.bias).reshape(4, 3))
    up = -gravity_b
    normal = force @ up
    z = foot @ up
    height = z - state.stance_z
    prev = state.contact
    f_on = params.f_on_n
    if "stance_planned" in sample:
        planned = jnp.asarray(sample["stance_planned"], dtype)
        f_on = f_on * (planned + (1.0 - planned) * params.planned_gain)
    threshold = prev * params.f_off_n + (1.0 - prev) * f_on
    low = _greater(params.height_max_m, height, params.height_max_m, temperature)
    contact = _greater(normal, threshold, params.f_on_n, temperature) * low
    swing = 1.0 - (1.0 - _greater(params.f_learn_n, normal, params.f_on_n, temperature)) * low
    a_bias = dt / (params.bias_time_s + dt) * jnp.repeat(swing, 3)
    a_z = dt / (STANCE_HEIGHT_TIME_S + dt) * contact
    new = ContactState(
        t=t,
        qd=qd,
        residual=residual,
        bias=state.bias + a_bias * (residual - state.bias),
        stance_z=state.stance_z + a_z * (z - state.stance_z),
        contact=contact,
    )
    return new, (contact, normal, height)


def contact_init(robot: Robot, params: ContactParams, sample: dict, temperature=None):
    """The state before a log's first sample: at rest there, feet where they stand."""
    q, qd, tau, gravity_b = (sample[k] for k in ("q", "qd", "tau", "gravity_b"))
    dtype = q.dtype
    g = gravity_b * jnp.asarray(robot.gravity_mps2, dtype)
    zeros = jnp.zeros_like(qd)
    tau_model, jac, foot = _leg_dynamics(robot, q, qd, zeros, g)
    residual = tau - tau_model.reshape(12) - _passive(robot, qd, zeros, dtype)
    force = jax.vmap(_solve_grf)(jac, residual.reshape(4, 3))
    contact = _greater(force @ -gravity_b, params.f_on_n, params.f_on_n, temperature)
    return ContactState(t=sample["t"], qd=qd, residual=residual, bias=zeros,
                        stance_z=foot @ -gravity_b, contact=contact)  # fmt: skip


def dynamic_contact(
    robot: Robot,
    params: ContactParams,
    log: dict,
    temperature=None,
    state: ContactState | None = None,
):
    """Contact of each foot from the full leg dynamics, fused with foot height (SPEC §3).

    Per sample k (dt from ``t``), per leg, everything in B:

    1. joint accelerations by finite differences, q̈ = (q̇_k − q̇_{k−1}) / dt;
    2. residual joint torques r = τ − (M(q) q̈ + h(q, q̇)) − (I_a q̈ + d q̇ + f tanh(q̇ / ω_f)):
       the links' inverse dynamics by RNEA (``leg_dynamics.leg_terms``; trunk fixed, gravity
       along ``gravity_b``), the rotors' armature I_a, the joints' viscous damping
       d and dry friction f of the model (``robot.joint_*``) — in swing, with no
       ground force, r is the torque sensors' bias and noise only;
    3. r low-passed at ``cutoff_hz`` (the finite-difference q̈ is noisy), a learnt
       bias b removed, and the ground force F = −(Jᵀ)⁻¹ (r − b) (``_solve_grf``);
       its normal component F_n = F · (−ĝ);
    4. foot height above where the foot last stood, h = x_f · (−ĝ) − z_stance
       (z_stance follows the foot while in contact, time constant 50 ms);
    5. contact with hysteresis: α = [F_n > f_off] if α_{k−1} else [F_n > f_on],
       and never while h > height_max (a foot high in the air is in swing). With
       ``stance_planned`` in the log, f_on is ×planned_gain during planned swing;
    6. a leg confidently in swing (F_n < f_learn or h > height_max) learns its
       torque bias: b ← b + dt / (τ_b + dt) (r − b).

    Soft form (``temperature``): each comparison a > b is σ((a − b) / (T s)),
    s = f_on (forces) or height_max (heights); the hysteresis state and the
    gates then carry the soft values, so the estimate is differentiable in
    every parameter and tends to the hard one as T → 0.

    Args:
      robot: the robot (static): chain and the joints' passive terms.
      params: ``ContactParams``.
      log: one log's arrays: ``t`` (T,) [s], ``q``, ``qd``, ``tau`` (T, 12);
        optional ``gravity_b`` (T, 3) unit vector (default level ground) and
        ``stance_planned`` (T, 4).
      temperature: None for the hard estimate, else the soft form's T.
      state: the ``ContactState`` after a previous chunk of the same log (None:
        the log starts here, ``contact_init``).

    Returns:
      (contact (T, 4) (bool hard, float soft), normal force (T, 4) [N],
      foot height (T, 4) [m], final state).
    """
    q = jnp.asarray(log["q"])
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(jnp.float32)
    dtype = q.dtype
    n = q.shape[0]
    gravity = log.get("gravity_b")
    gravity = (jnp.broadcast_to(jnp.asarray(GRAVITY_DIRECTION_LEVEL, dtype), (n, 3))
               if gravity is None else jnp.asarray(gravity, dtype))  # fmt: skip
    xs = {"t": jnp.asarray(log["t"], dtype), "q": q, "qd": jnp.asarray(log["qd"], dtype),
          "tau": jnp.asarray(log["tau"], dtype), "gravity_b": gravity}  # fmt: skip
    if log.get("stance_planned") is not None:
        xs["stance_planned"] = jnp.asarray(log["stance_planned"], dtype)
    params = ContactParams(*(jnp.asarray(p, dtype) for p in params))
    if state is None:
        state = contact_init(robot, params, jax.tree.map(lambda x: x[0], xs), temperature)

    def body(carry, x):
        return contact_step(robot, params, carry, x, temperature)

    state, (contact, normal, height) = lax.scan(body, state, xs)
    if temperature is None:
        contact = contact > 0.5
    return contact, normal, height, state


def gate_ratio(params: ContactParams, normal, height):
    """The flag gate's force ratio of the dynamic estimate: F_n / f_on, 0 where the foot is high.

    (``estimator.flag_gate`` flags a leg while this exceeds φ; a foot above
    ``height_max_m`` is in swing whatever its force reads.)
    """
    return jnp.where(height < params.height_max_m, normal, 0.0) / params.f_on_n


def estimate_log(robot: Robot, model, log: dict):
    """Contact of a log, or of a batch of logs, with either contact model (SPEC §3).

    Args:
      robot: the robot (static).
      model: F_min [N] (the quasi-static ``estimate_contact``) or ``ContactParams``
        (``dynamic_contact``) — a config's ``Config.contact_model``.
      log: ``t`` (T,), ``q``, ``qd``, ``tau`` (..., T, 12), optional ``gravity_b``
        (..., T, 3) and, for the dynamic model, ``stance_planned`` (..., T, 4);
        leading axes are rollouts.

    Returns:
      (contact (..., T, 4) bool, ratio (..., T, 4)): the force over its threshold,
      ||F|| / F_min or ``gate_ratio`` (the estimator's flag gate).
    """
    if not isinstance(model, ContactParams):
        force, contact = estimate_contact(robot, log["q"], log["qd"], log["tau"],
                                          log.get("gravity_b"), float(model))  # fmt: skip
        return contact, jnp.linalg.norm(force, axis=-1) / float(model)
    keys = [k for k in ("q", "qd", "tau", "gravity_b", "stance_planned") if log.get(k) is not None]

    def one(*arrays):
        sub = dict(zip(keys, arrays, strict=True))
        contact, normal, height, _ = dynamic_contact(robot, model, {**sub, "t": log["t"]})
        return contact, gate_ratio(model, normal, height)

    fn = one
    for _ in range(jnp.ndim(log["q"]) - 2):
        fn = jax.vmap(fn)
    return fn(*(log[k] for k in keys))


class StreamingContact:
    """The dynamic contact estimate one sample at a time (a 1 kHz loop; SPEC §3).

    The same ``contact_step`` as ``dynamic_contact`` (one jit-compiled float64
    program), so its contact equals the batch estimate's on the same samples.

    Example::

        est = StreamingContact(robot, params)
        contact, ratio = est.step({"t": t, "q": q, "qd": qd, "tau": tau, "gravity_b": g})
    """

    def __init__(self, robot: Robot, params: ContactParams):
        self.robot, self.params = robot, params
        with jax.enable_x64(True):  # once, not per sample
            self._p = ContactParams(*(jnp.asarray(v, jnp.float64) for v in params))
        self._state = None
        self._init = jax.jit(lambda p, s: contact_init(robot, p, s))
        self._step = jax.jit(lambda p, st, s: contact_step(robot, p, st, s))

    def reset(self) -> None:
        """Forgets the state: the next sample starts a new log."""
        self._state = None

    def step(self, sample: dict) -> tuple[np.ndarray, np.ndarray]:
        """One sample (``t``, ``q``, ``qd``, ``tau``, optional ``gravity_b``, ``stance_planned``).

        Returns:
          (contact (4,) bool, the flag gate's ratio (4,) float64, ``gate_ratio``).
        """
        with jax.enable_x64(True):
            x = {k: jnp.asarray(sample[k], jnp.float64) for k in ("t", "q", "qd", "tau")}
            g = sample.get("gravity_b")
            x["gravity_b"] = jnp.asarray(GRAVITY_DIRECTION_LEVEL if g is None else g, jnp.float64)
            if sample.get("stance_planned") is not None:
                x["stance_planned"] = jnp.asarray(sample["stance_planned"], jnp.float64)
            p = self._p
            if self._state is None:
                self._state = self._init(p, x)
            self._state, (c, normal, height) = self._step(p, self._state, x)
            ratio = np.where(np.asarray(height) < float(self.params.height_max_m),
                             np.asarray(normal), 0.0) / float(self.params.f_on_n)  # fmt: skip
            return np.asarray(c) > 0.5, ratio
