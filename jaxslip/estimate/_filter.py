"""The slip-aware base-velocity filter (SPEC §11): one step, a scan over a log.

Frames and names: ``_b`` is the base frame B (x forward, y left, z up), ``_w``
the world frame W; SI units. State: the base velocity v in B and an
accelerometer bias b_a in B, with a 6x6 covariance P ordered (v, b_a).

Predict with the IMU (gyro ω̃, specific force f̃, g^b = G ĝ, ĝ = ``gravity_b``):

    v⁻ = v + dt (f̃ − b_a − ω̃ × v + g^b),   b_a⁻ = b_a,
    P⁻ = F P Fᵀ + diag(σ_acc² I, σ_bias² I) dt,   F = [[I − dt [ω̃]×, −dt I], [0, I]].

Every leg i gives a base-velocity measurement from its kinematics (a stance
foot at rest in W): z_i = −(ẋ_f,i^b + ω̃ × x_f,i^b), noise R = σ_leg² I, and

    y_i = z_i − v⁻   (before the update),   S = P⁻_vv + R,   d_i = y_iᵀ S⁻¹ y_i.

Gate (``p_i`` the pass value, α_i the contact):

    hard (temperature None):  p_i = [d_i < γ]
    soft (temperature T > 0): p_i = σ((γ − d_i) / T)

and "keep the most consistent stance leg" (``bloesch/LSE``'s outlier
restoration) when no leg passes: with n = Π_i (1 − α_i p_i) (1 in the hard form
exactly when no stance leg passes) and m_i the arg-min of d over the stance legs
(hard: one-hot; soft: softmax of −d_i / T over the legs, weighted by α_i),

    w_i = α_i p_i + ρ n α_i m_i,   ρ = ``restore_weight`` (1: LSE, 0: never).

All legs share R, so the weighted legs fuse into one measurement: with
W = Σ w_i, s = Σ w_i y_i, M = W P⁻_vv + σ_leg² I and A = M⁻¹ (information form
of Σ_i w_i R⁻¹, well defined at W = 0),

    v = v⁻ + P⁻_vv A s,   b_a = b_a⁻ + P⁻_bv A s,
    P_vv = σ_leg² P⁻_vv A,   P_vb = σ_leg² A P⁻_vb,   P_bb = P⁻_bb − W P⁻_bv A P⁻_vb,

the Kalman update with gain K = W P⁻ Hᵀ A, H = [I 0]. Only 3x3 inverses
appear, in closed form (no LAPACK: see ``jaxslip.model.kinematics.solve3``).
With σ_bias = 0 and a zero bias prior (``init_state``) the bias block stays
exactly zero: the filter is then the plain 3-state velocity filter.

Recovery (SPEC §11; issue 30: one corrupt sample must not blind the filter for the rest
of a log). Normal data never meets these bounds, so there the filter is the one above:

* an IMU sample is *rejected* where ω̃, f̃ or ĝ is not finite (for ĝ: the sum of its
  components), ||ω̃|| > ``MAX_GYRO_RADPS`` or ||f̃|| > ``MAX_ACC_MPS2``: its prediction
  is skipped (v⁻ = v, b_a⁻ = b_a, F = I; only the process noise Q dt is added: time
  passes) and, since z_i reads ω̃, every leg of that sample is rejected (ω̃ is taken as
  0 in its z_i);
* leg i's innovation is *rejected* where its IMU sample is, where y_i is not finite or
  ||y_i|| > ``MAX_INNOVATION_MPS``, or where d_i is not finite: it gets weight 0, as a
  gated leg, and is never the restored leg;
* a *diverged* state (||v|| > ``MAX_BASE_SPEED_MPS``, or v, b_a or P not finite: the
  sum of b_a's and P's entries not finite) is *reset* at the first sample with a
  plausible leg odometry (its IMU sample accepted and at least one stance leg with
  ||z_i|| ≤ ``MAX_BASE_SPEED_MPS``): the state becomes ``init_state`` with
  v = Σ α_i z_i / Σ α_i over those legs, and that sample is filtered with dt = 0, as a
  log's first sample is. Until then the diverged state is kept.

``FilterOutput`` says which legs and IMU samples were rejected and where it reset.

References: Bloesch et al., "State Estimation for Legged Robots - Consistent
Fusion of Leg Kinematics and IMU", RSS 2012 / 2013; ``bloesch/LSE``
(``FilterFLS::outlierDetection``: threshold 7.82, restoration).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

__all__ = [
    "DEFAULT_GATE",
    "GRAVITY_MPS2",
    "INIT_BIAS_STD_MPS2",
    "INIT_VEL_STD_MPS",
    "LSE_GATE",
    "MAX_ACC_MPS2",
    "MAX_BASE_SPEED_MPS",
    "MAX_GYRO_RADPS",
    "MAX_INNOVATION_MPS",
    "FilterInputs",
    "FilterOutput",
    "FilterParams",
    "FilterState",
    "default_params",
    "init_state",
    "inputs_from_log",
    "leg_odometry",
    "leg_velocities_b",
    "run",
    "slip_speed",
    "step",
]

#: ||g|| [m/s^2], as in the shipped model (MuJoCo's default ``opt.gravity``).
GRAVITY_MPS2 = 9.81
#: ``bloesch/LSE``'s kinematic outlier threshold: the 95 % χ² value, 3 d.o.f.
LSE_GATE = 7.82
#: SPEC §11's untuned gate (squared Mahalanobis distance, 3 d.o.f.).
DEFAULT_GATE = 16.0
#: Prior standard deviation of the base velocity at rest [m/s] (``init_state``).
INIT_VEL_STD_MPS = 0.1
#: Prior standard deviation of the accelerometer bias [m/s^2] (``init_state``).
INIT_BIAS_STD_MPS2 = 0.05
# Physical bounds of the recovery (module docstring; the one place of the Python filters,
# exported to C++ by jaxslip.detect.export_cpp). Far outside what a walking robot meets:
#: ||ω̃|| above which a gyro sample is rejected [rad/s] (MEMS gyros saturate at ~35), as
#: the log readers' plausibility limit too (``jaxslip.logs.IMU_GYRO_MAX_RADPS``).
MAX_GYRO_RADPS = 50.0
#: ||f̃|| above which an accelerometer sample is rejected [m/s^2]: 20 g (standard g), the
#: log readers' plausibility limit too (``jaxslip.logs.IMU_ACC_MAX_MPS2``).
MAX_ACC_MPS2 = 20.0 * 9.80665
#: ||v|| above which the state has diverged [m/s], and the bound of a plausible leg
#: odometry z_i; HyQ walks below 2 m/s, the fastest shipped robot (Go1) below 5 m/s.
MAX_BASE_SPEED_MPS = 10.0
#: ||y_i|| above which an innovation is rejected [m/s]: a plausible z_i and v⁻ differ less.
MAX_INNOVATION_MPS = 2.0 * MAX_BASE_SPEED_MPS


class FilterParams(NamedTuple):
    """Parameters of the filter (scalars; arrays or Python floats).

    Attributes:
      sigma_acc: velocity process noise σ_acc [m/s/√s] (IMU and model error).
      sigma_bias: accelerometer-bias random walk σ_bias [m/s^2/√s]; 0 with a
        zero bias prior means no bias state (``init_state``).
      sigma_leg: leg-velocity measurement noise σ_leg [m/s], R = σ_leg² I.
      gate: γ, squared Mahalanobis gate (3 d.o.f.); ``LSE_GATE`` = 7.82.
      restore_weight: ρ in [0, 1], weight of the most consistent stance leg
        when no stance leg passes the gate (1: ``bloesch/LSE``; 0: none).
    """

    sigma_acc: jax.Array | float = 0.006
    sigma_bias: jax.Array | float = 0.0
    sigma_leg: jax.Array | float = 0.03
    gate: jax.Array | float = DEFAULT_GATE
    restore_weight: jax.Array | float = 0.1


class FilterState(NamedTuple):
    """Filter state at one sample.

    Attributes:
      vel_b: (3,) base velocity v in B [m/s].
      bias_acc_b: (3,) accelerometer bias b_a in B [m/s^2].
      cov: (6, 6) covariance of (v, b_a), symmetric.
    """

    vel_b: jax.Array
    bias_acc_b: jax.Array
    cov: jax.Array


class FilterInputs(NamedTuple):
    """What a robot log has at one sample (never the simulator's truth).

    Attributes:
      dt: () time since the previous sample [s] (0 at a log's first sample).
      imu_gyro_b: (3,) gyro ω̃ in B [rad/s].
      imu_acc_b: (3,) accelerometer specific force f̃ = a − g in B [m/s^2].
      gravity_b: (3,) unit gravity direction ĝ in B (attitude estimate).
      foot_pos_b: (4, 3) foot positions x_f^b [m], legs LF, RF, LH, RH.
      foot_vel_b: (4, 3) foot velocities ẋ_f^b [m/s]. The sphere centres' (as logged) or,
        better, the contact points' (x_f + r ĝ, ẋ_f + ω_shin,rel × r ĝ, r the foot radius,
        ω_shin,rel the shin's angular velocity relative to B): a rolling foot's centre
        moves at ~r ω; with contact points the base-velocity error halves
        (experiments/README_estimator.md).
      contact: (4,) contact α (bool, or a probability in [0, 1]), e.g. from
        joint torques (SPEC §3).
    """

    dt: jax.Array
    imu_gyro_b: jax.Array
    imu_acc_b: jax.Array
    gravity_b: jax.Array
    foot_pos_b: jax.Array
    foot_vel_b: jax.Array
    contact: jax.Array


class FilterOutput(NamedTuple):
    """Per-sample outputs.

    Attributes:
      base_vel_b: (3,) updated base velocity in B [m/s].
      innovation_b: (4, 3) y_i = z_i − v⁻ in B [m/s], before the update; for a
        stance foot it is minus the foot's estimated velocity in W, in B.
      mahalanobis: (4,) d_i = y_iᵀ S⁻¹ y_i (every leg, in contact or not).
      weight: (4,) w_i, each leg's weight in the update (0 in swing).
      rejected: (4,) int32, 1 where leg i's innovation was rejected (not finite, absurd
        or its IMU sample rejected; module docstring), in contact or not.
      imu_rejected: () int32, 1 where this IMU sample was rejected (prediction skipped).
      reset: () int32, 1 where the state had diverged and was re-initialised here.
    """

    base_vel_b: jax.Array
    innovation_b: jax.Array
    mahalanobis: jax.Array
    weight: jax.Array
    rejected: jax.Array
    imu_rejected: jax.Array
    reset: jax.Array


def default_params(dtype=None) -> FilterParams:
    """SPEC §11's untuned values (with ρ = 0.1) as arrays of ``dtype``."""
    return jax.tree.map(lambda x: jnp.asarray(x, dtype), FilterParams())


def _cross(a: jax.Array, b: jax.Array) -> jax.Array:
    """Cross product a × b over the last axis (elementwise, broadcasting)."""
    return jnp.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def _mm(a: jax.Array, b: jax.Array) -> jax.Array:
    """3x3 @ 3x3 by elementwise products (no batched dot under vmap)."""
    return jnp.sum(a[..., :, :, None] * b[..., None, :, :], axis=-2)


def _mv(a: jax.Array, x: jax.Array) -> jax.Array:
    """3x3 @ 3 by elementwise products."""
    return jnp.sum(a * x[..., None, :], axis=-1)


def _inv_sym3(a: jax.Array) -> jax.Array:
    """Inverse of a symmetric positive definite 3x3 matrix (adjugate / det)."""
    c0 = _cross(a[1], a[2])
    c1 = _cross(a[2], a[0])
    c2 = _cross(a[0], a[1])
    det = jnp.dot(a[0], c0)
    adj = jnp.stack([c0, c1, c2], axis=-1)  # columns: cofactor rows of a symmetric a
    adj = 0.5 * (adj + adj.T)
    return adj / det


def _skew(x: jax.Array) -> jax.Array:
    """[x]×, (3, 3), with [x]× y = x × y."""
    z = jnp.zeros_like(x[0])
    return jnp.stack(
        [
            jnp.stack([z, -x[2], x[1]]),
            jnp.stack([x[2], z, -x[0]]),
            jnp.stack([-x[1], x[0], z]),
        ]
    )


def _sym(a: jax.Array) -> jax.Array:
    return 0.5 * (a + a.T)


def leg_velocities_b(
    foot_pos_b: jax.Array, foot_vel_b: jax.Array, imu_gyro_b: jax.Array
) -> jax.Array:
    """Base-velocity measurements of the legs, z_i = −(ẋ_f,i^b + ω̃ × x_f,i^b).

    The base velocity in B that makes foot i stand still in W (SPEC §11,
    thesis eq. 4.1.1 with ẋ_f^w = 0).

    Args:
      foot_pos_b: (..., 4, 3) foot positions in B [m].
      foot_vel_b: (..., 4, 3) foot velocities in B [m/s].
      imu_gyro_b: (..., 3) gyro in B [rad/s].

    Returns:
      (..., 4, 3) z in B [m/s].
    """
    return -(foot_vel_b + _cross(imu_gyro_b[..., None, :], foot_pos_b))


def init_state(
    params: FilterParams,
    vel_b: jax.Array | None = None,
    vel_std_mps: float = INIT_VEL_STD_MPS,
    bias_std_mps2: float = INIT_BIAS_STD_MPS2,
    dtype=None,
) -> FilterState:
    """The filter's state at a log's first sample: the robot at rest by default.

    The bias prior is bias_std_mps2² I where ``params.sigma_bias`` > 0 and zero
    where it is 0 (then the bias is never estimated: no bias state).

    Args:
      params: filter parameters (only ``sigma_bias`` is read).
      vel_b: (3,) initial base velocity in B [m/s]; None: zero (at rest).
      vel_std_mps: prior standard deviation of each velocity component [m/s].
      bias_std_mps2: prior standard deviation of each bias component [m/s^2].
      dtype: float dtype (None: JAX's default float).

    Returns:
      FilterState with zero bias.
    """
    dtype = jnp.zeros((), dtype).dtype if dtype is None else dtype
    vel_b = jnp.zeros(3, dtype) if vel_b is None else jnp.asarray(vel_b, dtype)
    bias_var = jnp.where(jnp.asarray(params.sigma_bias) > 0, bias_std_mps2**2, 0.0)
    diag = jnp.concatenate([jnp.full(3, vel_std_mps**2, dtype), jnp.full(3, bias_var, dtype)])
    return FilterState(vel_b=vel_b, bias_acc_b=jnp.zeros(3, dtype), cov=jnp.diag(diag))


def _weights(d: jax.Array, alpha: jax.Array, params: FilterParams, temperature) -> jax.Array:
    """Gate weights w_i (4,) of SPEC §11 with LSE's restoration (module docstring).

    A rejected leg comes with α_i = 0 and d_i = inf (``step``): weight 0, never restored.
    """
    in_contact = alpha > 0
    if temperature is None:
        passed = (d < params.gate).astype(d.dtype)
        masked = jnp.where(in_contact, d, jnp.inf)
        best = jax.nn.one_hot(jnp.argmin(masked), 4, dtype=d.dtype)
        best = best * jnp.any(in_contact).astype(d.dtype)
    else:
        t = jnp.asarray(temperature, d.dtype)
        passed = jax.nn.sigmoid((params.gate - d) / t)
        d_min = jnp.min(jnp.where(in_contact, d, jnp.inf))
        d_min = jnp.where(jnp.isfinite(d_min), d_min, 0.0)
        logits = jnp.where(in_contact, -(d - d_min) / t, -jnp.inf)
        e = alpha * jnp.exp(logits)  # e_i = α_i exp(-(d_i - d_min) / T)
        total = jnp.sum(e)
        best = e / jnp.where(total > 0, total, 1.0)
    gated = alpha * passed
    none_passed = jnp.prod(1.0 - gated)
    return gated + params.restore_weight * none_passed * alpha * best


def step(
    state: FilterState,
    inputs: FilterInputs,
    params: FilterParams,
    temperature: jax.Array | float | None = None,
) -> tuple[FilterState, FilterOutput]:
    """One predict + gated update of the filter (SPEC §11; module docstring).

    The definition of the filter: the numpy reference
    (``tests/_estimate_reference.py``) and the streaming step
    (``jaxslip.estimate.stream``) mirror it and are tested against it.

    Args:
      state: the state at the previous sample.
      inputs: this sample's inputs (shapes as in ``FilterInputs``).
      params: filter parameters (cast to the state's dtype).
      temperature: None for the hard gate w_i = α_i [d_i < γ]; T > 0 (same
        units as d) for the soft gate w_i = α_i σ((γ − d_i) / T).

    Returns:
      (new state, FilterOutput).
    """
    dtype = state.vel_b.dtype
    p = FilterParams(*(jnp.asarray(x, dtype) for x in params))
    u = FilterInputs(*(jnp.asarray(x, dtype) for x in inputs))
    eye = jnp.eye(3, dtype=dtype)

    # recovery (module docstring): reject the IMU sample, reset a diverged state
    imu_ok = (
        (jnp.sum(u.imu_gyro_b * u.imu_gyro_b) <= MAX_GYRO_RADPS**2)
        & (jnp.sum(u.imu_acc_b * u.imu_acc_b) <= MAX_ACC_MPS2**2)
        & jnp.isfinite(jnp.sum(u.gravity_b))
    )  # a NaN compares False; the squared norms of ±inf are inf
    omega = jnp.where(imu_ok, u.imu_gyro_b, 0.0)
    acc_b = jnp.where(imu_ok, u.imu_acc_b, 0.0)
    gravity_b = jnp.where(imu_ok, u.gravity_b, 0.0)
    z = leg_velocities_b(u.foot_pos_b, u.foot_vel_b, omega)
    odo_leg = imu_ok & (u.contact > 0) & (jnp.sum(z * z, axis=-1) <= MAX_BASE_SPEED_MPS**2)
    odo_alpha = jnp.where(odo_leg, u.contact, 0.0)
    odo_total = jnp.sum(odo_alpha)
    odo_z = jnp.where(odo_leg[:, None], z, 0.0)
    vel_odo = jnp.sum(odo_alpha[:, None] * odo_z, axis=0) / jnp.where(odo_total > 0, odo_total, 1.0)
    diverged = ~(
        (jnp.sum(state.vel_b * state.vel_b) <= MAX_BASE_SPEED_MPS**2)
        & jnp.isfinite(jnp.sum(state.cov) + jnp.sum(state.bias_acc_b))
    )  # a sum is finite where its terms are (or it overflows: a diverged state anyway)
    reset = diverged & jnp.any(odo_leg)
    fresh = init_state(p, vel_b=vel_odo, dtype=dtype)
    state = jax.tree.map(lambda a, b: jnp.where(reset, a, b), fresh, state)
    dt_noise = jnp.where(reset, 0.0, u.dt)  # Q dt: time passes, except at a reset
    dt = jnp.where(imu_ok, dt_noise, 0.0)  # the prediction's dt: 0 where skipped

    v, b = state.vel_b, state.bias_acc_b
    cov_vv, cov_vb, cov_bb = state.cov[:3, :3], state.cov[:3, 3:], state.cov[3:, 3:]

    # predict (SPEC §11)
    g_b = GRAVITY_MPS2 * gravity_b
    v_pred = v + dt * (acc_b - b - _cross(omega, v) + g_b)
    f = eye - dt * _skew(omega)
    f_vb = _mm(f, cov_vb)
    cov_vv = (
        _mm(_mm(f, cov_vv), f.T)
        - dt * (f_vb + f_vb.T)
        + (dt * dt) * cov_bb
        + (p.sigma_acc**2 * dt_noise) * eye
    )
    cov_vv = _sym(cov_vv)
    cov_vb = f_vb - dt * cov_bb
    cov_bb = cov_bb + (p.sigma_bias**2 * dt_noise) * eye

    # innovations and Mahalanobis distances, all legs share S = P_vv + R
    r = p.sigma_leg**2
    y = z - v_pred
    s_inv = _inv_sym3(cov_vv + r * eye)
    d = jnp.sum(y * _mv(s_inv, y), axis=-1)
    usable = imu_ok & (jnp.sum(y * y, axis=-1) <= MAX_INNOVATION_MPS**2) & jnp.isfinite(d)

    # gated update in information form (one fused measurement)
    alpha = jnp.where(usable, u.contact, 0.0)
    w = _weights(jnp.where(usable, d, jnp.inf), alpha, p, temperature)
    w_sum = jnp.sum(w)
    s = jnp.sum(w[:, None] * jnp.where(usable[:, None], y, 0.0), axis=0)
    a = _inv_sym3(w_sum * cov_vv + r * eye)
    k_v = _mm(cov_vv, a)  # P_vv A
    k_b = _mm(cov_vb.T, a)  # P_bv A
    new_v = v_pred + _mv(k_v, s)
    new_b = b + _mv(k_b, s)
    new_vv = r * _sym(k_v)
    new_vb = r * _mm(a, cov_vb)
    new_bb = _sym(cov_bb - w_sum * _mm(k_b, cov_vb))
    cov = jnp.concatenate(
        [
            jnp.concatenate([new_vv, new_vb], axis=1),
            jnp.concatenate([new_vb.T, new_bb], axis=1),
        ],
        axis=0,
    )
    flag = lambda x: jnp.asarray(x, jnp.int32)  # noqa: E731
    out = FilterOutput(
        base_vel_b=new_v,
        innovation_b=y,
        mahalanobis=d,
        weight=w,
        rejected=flag(~usable),
        imu_rejected=flag(~imu_ok),
        reset=flag(reset),
    )
    return FilterState(vel_b=new_v, bias_acc_b=new_b, cov=cov), out


def run(
    inputs: FilterInputs,
    params: FilterParams,
    state0: FilterState | None = None,
    temperature: jax.Array | float | None = None,
    unroll: int = 1,
) -> tuple[FilterState, FilterOutput]:
    """``step`` scanned over a log (``lax.scan`` over the leading time axis).

    Resumable: ``run(b, p, run(a, p)[0])`` equals ``run(concat(a, b), p)``, so
    a long log can be filtered in chunks and gradients taken on windows with
    a warm-started state. Batch over rollouts with ``jax.vmap``; jit at the
    call site.

    Args:
      inputs: FilterInputs with a leading time axis T (dt (T,), ...).
      params: filter parameters.
      state0: state before the first sample; None: ``init_state(params)`` in
        the inputs' dtype (robot at rest).
      temperature: None (hard gate) or T > 0 (soft gate), as in ``step``.
      unroll: ``lax.scan`` unroll factor (speed only).

    Returns:
      (final state, FilterOutput with a leading time axis T).
    """
    if state0 is None:
        state0 = init_state(params, dtype=jnp.result_type(inputs.imu_acc_b, float))
    return lax.scan(lambda c, x: step(c, x, params, temperature), state0, inputs, unroll=unroll)


def inputs_from_log(
    t: jax.Array,
    imu_gyro_b: jax.Array,
    imu_acc_b: jax.Array,
    gravity_b: jax.Array,
    foot_pos_b: jax.Array,
    foot_vel_b: jax.Array,
    contact: jax.Array,
    t_prev: float | None = None,
    dtype=None,
) -> FilterInputs:
    """FilterInputs from a log's arrays (time leading; rollouts may lead t's axis).

    Args:
      t: (T,) sample times [s], strictly increasing (shared by a batch).
      imu_gyro_b: (..., T, 3) [rad/s].
      imu_acc_b: (..., T, 3) specific force [m/s^2].
      gravity_b: (..., T, 3) unit gravity direction in B.
      foot_pos_b: (..., T, 4, 3) [m].
      foot_vel_b: (..., T, 4, 3) [m/s].
      contact: (..., T, 4) bool or in [0, 1].
      t_prev: time of the sample before t[0] (a log cut in chunks); None: the
        log starts at t[0] and dt[0] = 0.
      dtype: float dtype of the result (None: JAX's default float).

    Returns:
      FilterInputs with dt (..., T) = t_k − t_{k−1}.
    """
    t = jnp.asarray(t, dtype)
    first = t[:1] if t_prev is None else jnp.asarray([t_prev], t.dtype)
    dt = jnp.diff(t, prepend=first)
    arr = lambda x: jnp.asarray(x, t.dtype)  # noqa: E731
    gyro = arr(imu_gyro_b)
    return FilterInputs(
        dt=jnp.broadcast_to(dt, gyro.shape[:-1]),
        imu_gyro_b=gyro,
        imu_acc_b=arr(imu_acc_b),
        gravity_b=arr(gravity_b),
        foot_pos_b=arr(foot_pos_b),
        foot_vel_b=arr(foot_vel_b),
        contact=arr(contact),
    )


def _safe_norm(x: jax.Array) -> jax.Array:
    """||x|| over the last axis with a zero (not NaN) gradient at x = 0."""
    sq = jnp.sum(x * x, axis=-1)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def slip_speed(innovation_b: jax.Array, gravity_b: jax.Array) -> jax.Array:
    """Horizontal foot speed in W: the innovation's part orthogonal to gravity.

    s_i = ||y_i − (y_i · ĝ) ĝ||, ĝ = gravity_b / ||gravity_b|| (SPEC §11's slip
    signal before the low-pass filter). For a stance foot y_i = −ẋ_f,i^w
    expressed in B, so s_i is the foot's horizontal speed in W [m/s].

    Args:
      innovation_b: (..., 4, 3) innovations in B [m/s].
      gravity_b: (..., 3) gravity direction in B.

    Returns:
      (..., 4) s [m/s].
    """
    g = gravity_b / _safe_norm(gravity_b)[..., None]
    g = g[..., None, :]
    horizontal = innovation_b - jnp.sum(innovation_b * g, axis=-1, keepdims=True) * g
    return _safe_norm(horizontal)


def leg_odometry(
    foot_pos_b: jax.Array,
    foot_vel_b: jax.Array,
    imu_gyro_b: jax.Array,
    contact: jax.Array,
) -> jax.Array:
    """Plain leg odometry: the contact-weighted mean of z_i (no IMU, no gate).

    The comparison baseline for the filter's base velocity. Where no leg is in
    contact, the last estimate is held (zero before the first contact).

    Args:
      foot_pos_b: (T, 4, 3) foot positions in B [m].
      foot_vel_b: (T, 4, 3) foot velocities in B [m/s].
      imu_gyro_b: (T, 3) gyro in B [rad/s].
      contact: (T, 4) bool or in [0, 1].

    Returns:
      (T, 3) base velocity in B [m/s].
    """
    z = leg_velocities_b(foot_pos_b, foot_vel_b, imu_gyro_b)
    alpha = jnp.asarray(contact, z.dtype)
    total = jnp.sum(alpha, axis=-1)
    has = total > 0
    mean = jnp.sum(alpha[..., None] * z, axis=-2) / jnp.where(has, total, 1.0)[..., None]
    idx = lax.cummax(jnp.where(has, jnp.arange(has.shape[0]), -1), axis=0)
    held = mean[jnp.maximum(idx, 0)]
    return jnp.where((idx >= 0)[:, None], held, 0.0)
