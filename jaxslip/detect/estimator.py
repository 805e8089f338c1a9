"""The slip-aware state estimator as a detector (SPEC §11): the filter's innovations flag slips.

Signals of one log: the filter of ``jaxslip.estimate`` (IMU prediction of the
base velocity in B, every stance leg's kinematic velocity as a measurement,
Mahalanobis gate) gives per leg the innovation y_i = z_i − v⁻, taken before
the update: minus the foot's estimated world-frame velocity, in B. Its part
orthogonal to gravity is the foot's horizontal speed in W (``slip_speed``),
low-pass filtered as in SPEC §10. A stance foot that slides is a measurement
that disagrees with the filter. Where the filter rejects a leg's innovation (not
finite or absurd, or its IMU sample rejected: ``jaxslip.estimate``'s recovery, issue
30), that leg's filtered slip speed holds its previous value: a corrupt sample neither
poisons the low-pass nor reads as a slip.

Rule (``rule``), per leg, with hysteresis θ_off = h θ_on (h ∈ (0, 1]) and a
debounce D (the speed stays above θ_on for D before the flag rises; touchdown
scuffs of a few ms are not slip events, SPEC §8):

    β_k = α_k ∧ ((s_k > θ_on ∧ count_k > D − dt/2) ∨ (β_{k−1} ∧ s_k > θ_off)),

soft: each comparison a > b becomes σ((a − b)/T), ∧ a product and ∨ the
probabilistic sum 1 − (1 − a)(1 − b). The filter's gate softens with its own
temperature (w_i = α_i σ((γ − d_i)/T_γ)); temperatures are (T_γ, T_θ, T_D, T_φ).

Flag gate (``flag_gate``): α in the rule above is the filter's contact input,
or, where contact was estimated from the joint torques (SPEC §3, the log's
``contact_force_ratio`` r_k = ‖F̂_k‖ / F_min), a lower cut for the flag alone:

    α^flag_k = α_k ∨ (r_k > φ)   for φ < 1;   α^flag_k = α_k   for φ = 1,

the filter still updating with α_k. A foot that slides at touchdown or
lift-off, while its force is between φ F_min and F_min, can then be flagged
(issue 21: φ = ½ adds 4–7 points of trot event recall). φ = 1, the default,
is the detector as it was; so is any log without ``contact_force_ratio``
(contact given, not estimated).

Tuned: σ_acc, σ_leg, γ, the cut-off, θ_on per leg and h. D and φ are chosen,
not tuned by gradient (``jaxslip tune --operating-point events`` picks them
with θ by an event-level criterion, ``jaxslip.tune.operating``). Inputs are
what a robot log has: the feet's kinematics (joint encoders), the IMU (gyro,
specific force, gravity direction) and contact estimated from joint torques.
``UNTUNED`` is the fixed-gate reference (LSE's χ² 7.82, SPEC §11's noises).
"""

import math
from collections.abc import Mapping
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from jaxslip import estimate
from jaxslip.detect import core, signals

# lax.scan unroll factor of the filter's and the rule's scans, per JAX backend (speed
# only: the same arithmetic, fused across more steps). Each scan step is a handful of
# small kernels; on a GPU their launches, not the arithmetic, set a step's cost. H100,
# 2026-12-15 (benchmarks/bench_tune.py, 1024 x 10 s): unroll 8 halves a tuner step
# (0.205 -> 0.094 s) but compiles 21 s longer, more than 120 steps save, so 1 there too.
SCAN_UNROLL = {"cpu": 1}


def scan_unroll() -> int:
    """The unroll factor of this backend (``SCAN_UNROLL``; 1 where it names none)."""
    return SCAN_UNROLL.get(jax.default_backend(), 1)


class Params(NamedTuple):
    """Parameters of the estimator detector (SPEC §11 names and units).

    Attributes:
      sigma_acc: () velocity process noise σ_acc [m/s/√s].
      sigma_bias: () accelerometer-bias random walk [m/s²/√s]; 0 = no bias state.
      sigma_leg: () leg-velocity measurement noise σ_leg [m/s].
      gate: () γ, squared Mahalanobis gate (3 d.o.f.; ``bloesch/LSE``: 7.82).
      restore_weight: () weight of the most consistent stance leg when none passes.
      lowpass_cutoff_hz: () cut-off of the slip-speed filter [Hz]; inf = none.
      threshold_mps: (4,) θ_on per leg [m/s] on the horizontal foot speed in W.
      hysteresis: () h = θ_off / θ_on in (0, 1] (1: no hysteresis).
      min_duration_s: () D, how long the speed must stay above θ_on before the
        flag rises [s] (0: at once); not tuned (see ``rule``).
      flag_contact_fraction: () φ ∈ (0, 1], the flag gate's cut on the torque
        contact estimate's ‖F̂‖ / F_min (``flag_gate``; 1: α alone); not tuned.
    """

    sigma_acc: jax.Array
    sigma_bias: jax.Array
    sigma_leg: jax.Array
    gate: jax.Array
    restore_weight: jax.Array
    lowpass_cutoff_hz: jax.Array
    threshold_mps: jax.Array
    hysteresis: jax.Array
    min_duration_s: jax.Array
    flag_contact_fraction: jax.Array = 1.0


_F = estimate.FilterParams()  # the filter's defaults: SPEC §11's untuned values
FIELDS = (
    core.Param("sigma_acc", "velocity process noise σ_acc [m/s/√s]", _F.sigma_acc, low=0.0,
               transform=core.LogInterval(1e-4, 1.0)),
    core.Param("sigma_bias", "accelerometer-bias random walk [m/s²/√s]; 0: no bias state",
               _F.sigma_bias, low=0.0, low_open=False),
    core.Param("sigma_leg", "leg-velocity measurement noise σ_leg [m/s]", _F.sigma_leg,
               low=0.0, transform=core.LogInterval(1e-3, 0.5)),
    core.Param("gate", "Mahalanobis gate γ (squared, 3 d.o.f.)", _F.gate, low=0.0,
               transform=core.LogInterval(1.0, 1000.0)),
    core.Param("restore_weight", "weight of the most consistent stance leg when no leg "
               "passes the gate (LSE: 1)", _F.restore_weight, low=0.0, high=1.0,
               low_open=False, high_open=False),
    core.Param("lowpass_cutoff_hz", "cut-off of the slip-speed low-pass [Hz], null = none",
               100.0, low=0.0, nullable=True, transform=core.LogInterval(1.0, 500.0)),
    core.Param("threshold_mps", "θ_on per leg: horizontal foot speed in W [m/s]", 0.06,
               per_leg=True, low=0.0, transform=core.Positive(0.0)),
    core.Param("hysteresis", "h = θ_off / θ_on", 0.8, low=0.0, high=1.0, high_open=False,
               transform=core.Interval(0.0, 1.0)),
    core.Param("min_duration_s", "debounce D: how long the speed stays above θ_on before "
               "the flag rises [s]", 0.0, low=0.0, low_open=False),
    core.Param("flag_contact_fraction", "flag gate φ: besides α, a leg may be flagged where "
               "the torque contact estimate's ||F|| > φ F_min (1: α alone)", 1.0, low=0.0,
               high=1.0, high_open=False, optional=True),
)  # fmt: skip
UNTUNED = {"gate": estimate.LSE_GATE}  # the fixed χ² gate reference (SPEC §11, LSE)


class Signals(NamedTuple):
    """The estimator's signals of one log (leading axes free).

    Attributes:
      contact: (T, 4) α, the contact input.
      dt: (T,) time since the previous sample [s] (0 at a log's start).
      slip_speed: (T, 4) filtered horizontal foot speed in W [m/s].
      mahalanobis: (T, 4) d_i of the innovations.
      weight: (T, 4) each leg's weight in the filter update.
      base_vel_b: (T, 3) estimated base velocity in B [m/s].
      innovation_b: (T, 4, 3) innovations in B [m/s].
      force_ratio: (T, 4) r = ‖F̂‖ / F_min of the torque contact estimate (the log's
        ``contact_force_ratio``), or None where the log has none (``flag_gate``).
      filter_rejected: (T, 4) int32, 1 where the filter rejected leg i's innovation
        (its slip speed then holds; ``jaxslip.estimate`` recovery), or None.
      filter_imu_rejected: (T,) int32, 1 where the filter rejected the IMU sample
        (prediction skipped), or None.
      filter_reset: (T,) int32, 1 where the filter's diverged state was reset, or None.
    """

    contact: jax.Array
    dt: jax.Array
    slip_speed: jax.Array
    mahalanobis: jax.Array
    weight: jax.Array
    base_vel_b: jax.Array
    innovation_b: jax.Array
    force_ratio: jax.Array | None = None
    filter_rejected: jax.Array | None = None
    filter_imu_rejected: jax.Array | None = None
    filter_reset: jax.Array | None = None


class Carry(NamedTuple):
    """State after a chunk: the filter's state and the slip-speed low-pass state."""

    filter: estimate.FilterState
    lowpass: signals.LowpassCarry


def filter_params(params: Params) -> estimate.FilterParams:
    """The filter's parameters of the detector's."""
    return estimate.FilterParams(
        params.sigma_acc, params.sigma_bias, params.sigma_leg, params.gate, params.restore_weight
    )


def signals_fn(log: Mapping[str, jax.Array], params: Params, carry=None, temperature=None):
    """The filter over one log, its slip speed and the SPEC §10 low-pass, in one scan.

    One ``lax.scan`` whose step is ``estimate.step`` (the filter's definition),
    ``estimate.slip_speed`` and ``signals.lowpass_update``: the filter is
    sequential anyway, and one scan costs less than three (CPU and GPU alike).

    Args:
      log: ``t`` (T,), ``contact`` (T, 4), ``foot_pos_b``, ``foot_vel_b`` (T, 4, 3),
        ``imu_gyro_b``, ``imu_acc_b``, ``gravity_b`` (T, 3); optionally
        ``contact_force_ratio`` (T, 4) (passed on to the flag gate).
      params: ``Params``.
      carry: ``Carry`` of the previous chunk, or None (robot at rest at t_0).
      temperature: None (hard gate) or the (T_γ, T_θ, T_D, T_φ) temperatures; T_γ softens
        the gate.

    Returns:
      (``Signals``, ``Carry``).
    """
    t_gate, _, _, _ = core.temperatures(temperature, 4)
    t = jnp.asarray(log["t"])
    dtype = jnp.result_type(log["imu_acc_b"], float)
    inputs = estimate.inputs_from_log(
        t, log["imu_gyro_b"], log["imu_acc_b"], log["gravity_b"], log["foot_pos_b"],
        log["foot_vel_b"], log["contact"], t_prev=None if carry is None else carry.lowpass.t,
        dtype=dtype,
    )  # fmt: skip
    fparams = filter_params(params)
    cutoff = jnp.asarray(params.lowpass_cutoff_hz, dtype)
    gain = signals.lowpass_gain(inputs.dt, cutoff)
    if carry is None:  # y_0 = x_0: a gain of 1 from y = 0 (exact)
        state0 = estimate.init_state(fparams, dtype=dtype)
        y0 = jnp.zeros(4, dtype)
        gain = gain.at[0].set(1.0)
    else:
        state0, y0 = carry.filter, jnp.asarray(carry.lowpass.y, dtype)
    no_filter = jnp.isinf(cutoff)

    def step(c, x):
        state, y = c
        u, a = x
        state, out = estimate.step(state, u, fparams, t_gate)
        speed = estimate.slip_speed(out.innovation_b, u.gravity_b)
        new = jnp.where(no_filter, speed, signals.lowpass_update(y, speed, a))
        y = jnp.where(out.rejected > 0, y, new)  # a rejected innovation: hold
        return (state, y), (out, y)

    (state, y), (out, speed) = lax.scan(step, (state0, y0), (inputs, gain), unroll=scan_unroll())
    sig = Signals(log["contact"], inputs.dt, speed, out.mahalanobis, out.weight,
                  out.base_vel_b, out.innovation_b, log.get("contact_force_ratio"),
                  out.rejected, out.imu_rejected, out.reset)  # fmt: skip
    return sig, Carry(state, signals.LowpassCarry(y, t[-1]))


def rule(contact, speed, previous, count, dt, on, off, duration, t_thr=None, t_dur=None):
    """One sample of the flag rule, with hysteresis and a debounce; hard or soft.

    count_k = [α ∧ s > θ_on] (count_{k−1} + dt) is how long the speed has been
    above θ_on [s]; the flag rises once that lasts D = ``duration`` (D = 0: at
    once) and holds while s > θ_off (h θ_on):

        β_k = α ∧ ((s > θ_on ∧ count_k > D − dt/2) ∨ (β_{k−1} ∧ s > θ_off)).

    Soft (temperatures ``t_thr`` for the speeds, ``t_dur`` [s] for the
    duration): each comparison a > b is σ((a − b)/T), ∧ the product and ∨ the
    probabilistic sum 1 − (1 − a)(1 − b). The one place the rule is written:
    ``flags_fn`` calls it on arrays, the streaming stepper on Python floats.

    Returns:
      (β_k, count_k).
    """
    fire = core.greater(speed, on, t_thr)
    hold = core.greater(speed, off, t_thr)
    if t_thr is None:
        up = contact & fire
        count = (count + dt) * up
        beta = (up & (count > duration - 0.5 * dt)) | (contact & previous & hold)
        return beta, count
    up = contact * fire
    count = (count + dt) * up
    ready = core.greater(count, duration - 0.5 * dt, t_dur)
    beta = 1.0 - (1.0 - up * ready) * (1.0 - contact * previous * hold)
    return beta, count


def flag_gate(contact, ratio, fraction, temperature=None):
    """α^flag, the contact the flag rule reads (module docstring; SPEC §3, §11).

    Hard: α ∨ (r > φ) where φ < 1, else α. Soft (``temperature`` T_φ): the
    probabilistic sum 1 − (1 − α)(1 − σ((r − φ)/T_φ)) where φ < 1, else α, so
    φ = 1 is exactly the ungated rule in both forms. Arrays or Python floats.

    Args:
      contact: α (bool, or float in the soft form).
      ratio: r = ‖F̂‖ / F_min of the torque contact estimate, or None (α^flag = α).
      fraction: φ ∈ (0, 1].
      temperature: None (hard) or T_φ.
    """
    if ratio is None:
        return contact
    extra = core.greater(ratio, fraction, temperature)
    if temperature is None:
        return contact | (extra & (fraction < 1.0))
    return jnp.where(fraction < 1.0, core.any_of(contact, extra, soft=True), contact)


def flags_fn(sig: Signals, params: Params, temperature=None, carry=None):
    """The rule over time (``lax.scan``: hysteresis and debounce remember the past).

    ``temperature``: None (hard) or (T_γ, T_θ, T_D, T_φ); ``carry``: (β, count) of
    the previous chunk, or None (no flag, no count). The rule reads α^flag
    (``flag_gate``).
    """
    _, t_thr, t_dur, t_phi = core.temperatures(temperature, 4)
    soft = temperature is not None
    contact = sig.contact if soft else jnp.asarray(sig.contact, bool)
    contact = flag_gate(contact, sig.force_ratio, params.flag_contact_fraction, t_phi)
    on = params.threshold_mps
    off = on * params.hysteresis
    legs = sig.slip_speed.shape[-1:]
    dtype = sig.slip_speed.dtype
    if carry is None:
        carry = (jnp.zeros(legs, dtype if soft else bool), jnp.zeros(legs, dtype))

    def step(c, x):
        previous, count = c
        alpha, speed, dt = x
        beta, count = rule(alpha, speed, previous, count, dt, on, off,
                           params.min_duration_s, t_thr, t_dur)  # fmt: skip
        return (beta, count), beta

    dt = jnp.broadcast_to(sig.dt[:, None], sig.slip_speed.shape)
    carry, flags = lax.scan(step, carry, (contact, sig.slip_speed, dt), unroll=scan_unroll())
    return flags, carry


def soft_scales_fn(sig: Signals, stance, params: Params) -> jax.Array:
    """(s_γ, s_θ, s_D, s_φ): γ; stance slip speed's 90th percentile (≥ mean θ); max(D, dt); 1.

    s_φ = 1: the force ratio r = ‖F̂‖ / F_min is in units of F_min.
    """
    mask = jnp.asarray(stance, bool).reshape(-1)
    s = signals.masked_percentile(sig.slip_speed.reshape(-1), mask, 90.0)
    dt = jnp.max(sig.dt)
    scales = jnp.stack([params.gate, jnp.maximum(s, jnp.mean(params.threshold_mps)),
                        jnp.maximum(params.min_duration_s, dt),
                        jnp.ones_like(params.gate)])  # fmt: skip
    return jax.lax.stop_gradient(scales)


def outputs_fn(sig: Signals) -> dict:
    """SPEC §11 outputs of ``jaxslip detect --out`` besides slip and contact.

    With the filter's recovery (issue 30): ``filter_reset`` (T,) bool, where the
    diverged filter was re-initialised from leg odometry; ``filter_imu_rejected`` (T,)
    bool, where the IMU sample was rejected (its prediction skipped);
    ``filter_rejected`` (T, 4) bool, where leg i's innovation was rejected (weight 0).
    """
    out = {
        "slip_speed": sig.slip_speed,
        "base_vel_b": sig.base_vel_b,
        "innovation_b": sig.innovation_b,
        "mahalanobis": sig.mahalanobis,
        "weight": sig.weight,
    }
    for key in ("filter_reset", "filter_imu_rejected", "filter_rejected"):
        if getattr(sig, key) is not None:
            out[key] = getattr(sig, key) > 0
    return out


class Stream:
    """The hard estimator detector one sample at a time, in plain Python float64.

    ``estimate.StreamingFilter`` (the filter's step, mirrored in Python floats),
    then the slip speed, the SPEC §10 low-pass, ``flag_gate`` and ``rule``, in
    the order of the batch path; its flags equal ``detect_log``'s.
    """

    __slots__ = ("_params", "_filter", "_on", "_off", "_dur", "_phi", "_rc", "_t", "_y", "_beta",
                 "_count")  # fmt: skip

    def __init__(self, params: Params):
        self._params = params
        self._on = tuple(float(x) for x in params.threshold_mps)
        self._off = tuple(float(x) * float(params.hysteresis) for x in params.threshold_mps)
        self._dur = float(params.min_duration_s)
        self._phi = float(params.flag_contact_fraction)
        cutoff = float(params.lowpass_cutoff_hz)
        self._rc = None if math.isinf(cutoff) else 1.0 / (2.0 * math.pi * cutoff)
        self.reset()

    def reset(self) -> None:
        """Starts a new stream: the robot at rest, filters empty, no flag."""
        self._filter = estimate.StreamingFilter(filter_params(self._params))
        self._t = None
        self._y = [0.0] * 4  # filtered slip speed [m/s]
        self._beta = [False] * 4
        self._count = [0.0] * 4  # how long each leg's speed has been above θ_on [s]

    def cpp_constants(self) -> dict:
        """The C++ ``EstimatorParams`` (``jaxslip.detect.export_cpp``): this stepper's doubles.

        In the struct's order: the filter's σ², γ and ρ, the low-pass (on, RC [s], 0
        without it), θ_on and θ_off = h θ_on (4,), the debounce D [s], the filter's state
        at rest as ``reset`` makes it and its recovery bounds
        (``estimate.StreamingFilter.cpp_constants``), and the flag gate (on where φ < 1, φ).
        """
        f = estimate.StreamingFilter(filter_params(self._params)).cpp_constants()
        return {
            "q_acc": f["q_acc"],
            "q_bias": f["q_bias"],
            "r": f["r"],
            "gate": f["gate"],
            "restore_weight": f["restore_weight"],
            "lowpass": self._rc is not None,
            "lowpass_rc_s": 0.0 if self._rc is None else self._rc,
            "on_mps": self._on,
            "off_mps": self._off,
            "min_duration_s": self._dur,
            "vel0_b": f["vel0_b"],
            "bias0_b": f["bias0_b"],
            "pvv0": f["pvv0"],
            "pvb0": f["pvb0"],
            "pbb0": f["pbb0"],
            "bias_active": f["bias_active"],
            "max_gyro2": f["max_gyro2"],
            "max_acc2": f["max_acc2"],
            "max_speed2": f["max_speed2"],
            "max_innov2": f["max_innov2"],
            "flag_gate": self._phi < 1.0,
            "flag_fraction": self._phi,
        }

    @property
    def slip_speed(self) -> list:
        """Filtered slip speed of each leg after the last step [m/s]."""
        return list(self._y)

    def step(self, sample: Mapping) -> int:
        """One sample (``t``, ``contact``, the inputs, ``contact_force_ratio`` if any) → bits.

        Returns the four flags as bits (LF = bit 0).
        """
        t = float(sample["t"])
        previous = self._t
        a = core.stream_gain(self, t)
        gx, gy, gz = _seq(sample["gravity_b"])
        contact = _seq(sample["contact"])
        dt = 0.0 if previous is None else t - previous
        out = self._filter.step(
            dt, sample["imu_gyro_b"],
            sample["imu_acc_b"], (gx, gy, gz), sample["foot_pos_b"], sample["foot_vel_b"],
            contact,
        )  # fmt: skip
        inv = 1.0 / math.sqrt(gx * gx + gy * gy + gz * gz)
        gx, gy, gz = gx * inv, gy * inv, gz * inv
        y, beta, count, sqrt = self._y, self._beta, self._count, math.sqrt
        on, off, dur, phi = self._on, self._off, self._dur, self._phi
        ratio = sample.get("contact_force_ratio")
        ratio = None if ratio is None else _seq(ratio)
        bits = 0
        rejected = out.rejected
        for i, (ux, uy, uz) in enumerate(out.innovation_b):
            if rejected[i]:  # the filter rejected this innovation: the speed holds
                speed = y[i]
            else:
                along = ux * gx + uy * gy + uz * gz  # estimate.slip_speed
                hx, hy, hz = ux - along * gx, uy - along * gy, uz - along * gz
                speed = sqrt(hx * hx + hy * hy + hz * hz)
                if a is not None:
                    speed = signals.lowpass_update(y[i], speed, a)
            y[i] = speed
            alpha = bool(contact[i])
            if ratio is not None:
                alpha = flag_gate(alpha, float(ratio[i]), phi)
            b, count[i] = rule(alpha, speed, beta[i], count[i], dt, on[i], off[i], dur)
            beta[i] = b
            if b:
                bits |= 1 << i
        return bits


def _seq(x):
    return x.tolist() if hasattr(x, "tolist") else x


DETECTOR = core.Detector(
    name="estimator",
    doc="the slip-aware state estimator (SPEC §11): a stance foot's horizontal speed in W "
    "from the IMU + leg-odometry filter's innovation, with hysteresis",
    params_type=Params,
    fields=FIELDS,
    inputs=("foot_pos_b", "foot_vel_b", "imu_gyro_b", "imu_acc_b", "gravity_b"),
    signals=signals_fn,
    flags=flags_fn,
    calibrate=core.no_calibration,
    soft_scales=soft_scales_fn,
    stream=Stream,
    outputs=outputs_fn,
    grid=(
        ("gate", (7.82, 16.0, 32.0)),
        ("lowpass_cutoff_hz", (20.0, 100.0, 200.0)),
        ("hysteresis", (0.5, 0.8, 1.0)),
    ),
    curve=("threshold_mps", (0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.1, 0.15, 0.2, 0.3)),
    thresholds=(("slip_speed", "threshold_mps"),),
    optional_inputs=("contact_force_ratio",),
    operating_grid=(
        ("threshold_mps", tuple(round(0.03 + 0.005 * k, 3) for k in range(15))),  # 0.03-0.10
        ("min_duration_s", (0.0, 0.002, 0.004, 0.006, 0.008, 0.010, 0.012)),
        ("flag_contact_fraction", (1.0, 0.75, 0.5)),
    ),
    cpp=core.CppTarget("EstimatorParams", "EstimatorDetector"),
)
