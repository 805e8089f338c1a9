"""The thesis slip detector (Sec. 4.2, Algorithm 2) as a ``core.Detector``.

For each leg, per time step (SPEC §4):

* ΔV̄ (eq. 4.2.3) and ΔP (eq. 4.2.6), low-pass filtered (SPEC §10);
* ε_v (eq. 4.2.5): ∞ in swing; in stance an absolute per-leg value, calibrated
  (``calibrate``) as the p-th percentile of filtered stance ΔV̄ — pooled over
  calibration rollouts for the runtime, or over the log itself for the
  thesis's offline way (numpy's linear percentile);
* the rule (eq. 4.2.4, 4.2.9), written once in ``rule``:
  β = α ∧ (ΔV̄ > ε_v) ∧ (ΔP > ε_p); soft: α σ((ΔV̄ − ε_v)/T_v) σ((ΔP − ε_p)/T_p).

``DETECTOR`` is what the tuner, evaluation, sweeps, runtime and CLI use;
``DEFAULTS`` holds the thesis's hand-tuned values (the defaults to beat).
"""

import math
from collections.abc import Mapping
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxslip import schema
from jaxslip.detect import core, signals

M_MIN = 1e-3  # smallest margin the tuner reaches [m/s]
F_MIN_HZ = 1.0  # cut-off range of the tuner [Hz]: at 1 kHz, f_c >> 100 Hz is "no filter",
F_MAX_HZ = 500.0  # and f_c -> 0 freezes the filter
# Issue 30: a ΔV̄ or ΔP [m] beyond this (or not finite) is a corrupt sample, held by the
# low-pass (y_k = y_{k−1}) in JAX, Python and C++ alike. ΔV̄ = 1e6 is a velocity error of
# 3e5 m/s at m = 0.3 (1e3 m/s at the tuner's smallest m), ΔP = 1e6 m a foot 1000 km away.
MAX_SIGNAL = 1e6


class Params(NamedTuple):
    """Parameters of the thesis detector (hard, soft and runtime alike; SPEC §10 names).

    Attributes:
      margin_m: () margin m of eq. 4.2.3 [m/s], > 0.
      eps_v: (4,) absolute ΔV̄ thresholds LF, RF, LH, RH (calibrated from p).
      eps_v_percentile: () p in (0, 100) that calibrates eps_v (eq. 4.2.5).
      eps_p: () ΔP threshold ε_p [m], >= 0.
      lowpass_cutoff_hz: () filter cut-off f_c [Hz]; ``inf`` = no filter.
    """

    margin_m: jax.Array
    eps_v: jax.Array
    eps_v_percentile: jax.Array
    eps_p: jax.Array
    lowpass_cutoff_hz: jax.Array


FIELDS = (
    core.Param("margin_m", "margin m of eq. 4.2.3 [m/s]", 0.3, low=0.0,
               transform=core.Positive(M_MIN)),
    core.Param("eps_v", "absolute ΔV̄ thresholds ε_v per leg (eq. 4.2.5), calibrated as the "
               "p-th percentile of stance ΔV̄", 1.0, per_leg=True, low=0.0, calibrated=True),
    core.Param("eps_v_percentile", "percentile p that calibrates ε_v [%]", 99.0, low=0.0,
               high=100.0, transform=core.Interval(0.0, 100.0), calibrates=True),
    core.Param("eps_p", "ΔP threshold ε_p (eq. 4.2.9) [m]", 0.03, low=0.0, low_open=False,
               transform=core.Positive(0.0)),
    core.Param("lowpass_cutoff_hz", "low-pass cut-off of ΔV̄ and ΔP [Hz], null = no filter",
               20.0, low=0.0, nullable=True, transform=core.LogInterval(F_MIN_HZ, F_MAX_HZ)),
)  # fmt: skip

# The thesis's hand-tuned values (SPEC §4), ε_v calibrated from p.
DEFAULTS = {
    "crawl": {"margin_m": 0.3, "eps_v_percentile": 99.0, "eps_p": 0.03, "lowpass_cutoff_hz": 20.0},
    "trot": {"margin_m": 0.3, "eps_v_percentile": 95.0, "eps_p": 0.03, "lowpass_cutoff_hz": 20.0},
    "crawl_real": {"margin_m": 0.3, "eps_v_percentile": 95.0, "eps_p": 0.04,
                   "lowpass_cutoff_hz": 20.0},
}  # fmt: skip


class Signals(NamedTuple):
    """What the rule compares, per sample and leg: (T, 4) each (leading axes free).

    Attributes:
      contact: α, the contact input (bool, or in [0, 1] for the soft form).
      dv_bar: filtered ΔV̄ (dimensionless).
      dp: filtered ΔP [m].
    """

    contact: jax.Array
    dv_bar: jax.Array
    dp: jax.Array


def signals_fn(log: Mapping[str, jax.Array], params: Params, carry=None, temperature=None):
    """Filtered ΔV̄ (eq. 4.2.3) and ΔP (eq. 4.2.6) of one log, resumable (SPEC §10 filter).

    Args:
      log: ``t`` (T,), ``contact`` (T, 4), ``foot_pos_b``, ``foot_vel_b``,
        ``foot_pos_des_b``, ``foot_vel_des_b`` (T, 4, 3) in B [m, m/s].
      params: ``Params`` (margin_m and lowpass_cutoff_hz are used).
      carry: the ``signals.LowpassCarry`` of the previous chunk, or None.
      temperature: unused (the signals have no comparison to soften).

    Returns:
      (``Signals``, carry).
    """
    dv = signals.scaled_velocity_deviation(
        log["foot_vel_des_b"], log["foot_vel_b"], params.margin_m
    )  # (T, 4)
    dp = signals.position_deviation(log["foot_pos_des_b"], log["foot_pos_b"])
    y, carry = signals.lowpass_resume(
        jnp.stack([dv, dp], axis=-1), log["t"], params.lowpass_cutoff_hz, carry,
        max_abs=MAX_SIGNAL,
    )  # fmt: skip
    return Signals(log["contact"], y[..., 0], y[..., 1]), carry


def rule(contact, dv_bar, dp, eps_v, eps_p, t_v=None, t_p=None):
    """β = α ∧ (ΔV̄ > ε_v) ∧ (ΔP > ε_p) (eq. 4.2.4, 4.2.9); soft with temperatures t_v, t_p.

    The one place the thesis rule is written: ``flags_fn`` calls it on arrays, the
    streaming stepper on Python floats (the hard form avoids helper calls there).
    Soft: each comparison a > b becomes σ((a − b)/T), ∧ the product.
    """
    if t_v is None:
        return contact & (dv_bar > eps_v) & (dp > eps_p)
    return contact * core.greater(dv_bar, eps_v, t_v) * core.greater(dp, eps_p, t_p)


def flags_fn(sig: Signals, params: Params, temperature=None, carry=None):
    """The thesis rule on signals; ``temperature`` None (hard) or (T_v, T_p) / one T (soft)."""
    t_v, t_p = core.temperatures(temperature, 2)
    contact = sig.contact if temperature is not None else jnp.asarray(sig.contact, bool)
    return rule(contact, sig.dv_bar, sig.dp, params.eps_v, params.eps_p, t_v, t_p), carry


def calibrate_fn(sig: Signals, params: Params) -> Params:
    """ε_v per leg: the p-th percentile of stance ΔV̄ pooled over all samples (eq. 4.2.5).

    numpy's linear percentile (``signals.pooled_percentile``), differentiable in p
    and in ΔV̄; ∞ for a leg never in contact.
    """
    stance = jnp.asarray(sig.contact) > 0.5
    eps_v = signals.pooled_percentile(sig.dv_bar, stance, params.eps_v_percentile)
    return params._replace(eps_v=eps_v.astype(sig.dv_bar.dtype))


def soft_scales_fn(sig: Signals, stance: jax.Array, params: Params) -> jax.Array:
    """(s_v, s_p): 90th percentiles of stance ΔV̄ and ΔP [m], raised to the thresholds.

    ΔV̄ is O(1) and ΔP O(0.01 m), so one temperature cannot fit both comparisons.
    Raising each scale to its threshold (mean ε_v, ε_p) keeps a gradient when a
    start puts the threshold far above every sample. Not differentiated.
    """
    mask = jnp.asarray(stance, bool).reshape(-1)
    s_v = signals.masked_percentile(sig.dv_bar.reshape(-1), mask, 90.0)
    s_p = jnp.maximum(signals.masked_percentile(sig.dp.reshape(-1), mask, 90.0), 1e-4)
    s = jnp.stack([jnp.maximum(s_v, jnp.mean(params.eps_v)), jnp.maximum(s_p, params.eps_p)])
    return jax.lax.stop_gradient(s)


def outputs_fn(sig: Signals) -> dict:
    """Arrays of ``jaxslip detect --out`` besides slip and contact (SPEC §10)."""
    return {"dv_bar": sig.dv_bar, "dp": sig.dp}


class Stream:
    """The hard thesis detector one sample at a time, in plain Python float64 (1 kHz loop).

    Holds the low-pass state of ΔV̄ and ΔP for the four legs; uses the absolute
    ε_v (a stream cannot see its own future percentile). The arithmetic follows
    ``signals_fn`` in the same order, so the flags equal the batch path's (the
    signals agree to a few ulp: XLA fuses multiply-adds, Python does not). An input
    that is not finite or beyond ``MAX_SIGNAL`` holds that leg's output (issue 30).
    """

    __slots__ = ("_m", "_eps_v", "_eps_p", "_rc", "_t", "dv_bar", "dp")

    def __init__(self, params: Params):
        self._m = float(params.margin_m)
        self._eps_v = tuple(float(e) for e in params.eps_v)
        self._eps_p = float(params.eps_p)
        cutoff = float(params.lowpass_cutoff_hz)
        self._rc = None if math.isinf(cutoff) else 1.0 / (2.0 * math.pi * cutoff)
        self.reset()

    def reset(self) -> None:
        """Forgets the filter state; the next sample starts a new stream (y_0 = x_0)."""
        self._t = None
        self.dv_bar = [0.0] * 4  # filtered ΔV̄ after the last step
        self.dp = [0.0] * 4  # filtered ΔP [m] after the last step

    def cpp_constants(self) -> dict:
        """The C++ ``ThesisParams`` (``jaxslip.detect.export_cpp``): this stepper's doubles.

        In the struct's order: m, absolute ε_v (4,), ε_p, whether the low-pass is on, its
        RC [s] (0 without it) and the low-pass's recovery bound ``MAX_SIGNAL``.
        """
        return {
            "margin_m": self._m,
            "eps_v": self._eps_v,
            "eps_p": self._eps_p,
            "lowpass": self._rc is not None,
            "lowpass_rc_s": 0.0 if self._rc is None else self._rc,
            "max_signal": MAX_SIGNAL,
        }

    def step(self, sample: Mapping) -> int:
        """One sample (``t``, ``contact`` and the four foot arrays); returns flag bits (LF = 1)."""
        return self.step_bits(
            sample["t"], sample["foot_pos_b"], sample["foot_vel_b"], sample["foot_pos_des_b"],
            sample["foot_vel_des_b"], sample["contact"],
        )  # fmt: skip

    def step_bits(self, t, foot_pos_b, foot_vel_b, foot_pos_des_b, foot_vel_des_b, contact) -> int:
        """``step`` with positional arguments: eq. 4.2.3, 4.2.6, SPEC §10 filter, ``rule``."""
        t = float(t)
        pos, vel, pos_d, vel_d = (
            core.flat(foot_pos_b),
            core.flat(foot_vel_b),
            core.flat(foot_pos_des_b),
            core.flat(foot_vel_des_b),
        )
        alpha = contact.tolist() if hasattr(contact, "tolist") else contact
        m, eps_v, eps_p, sqrt = self._m, self._eps_v, self._eps_p, math.sqrt
        dv_bar, dp = self.dv_bar, self.dp
        a = core.stream_gain(self, t)
        bits = 0
        for i in range(4):
            j = 3 * i
            dx, dy, dz = vel_d[j], vel_d[j + 1], vel_d[j + 2]
            ex = (dx - vel[j]) / (abs(dx) + m)  # eq. 4.2.3
            ey = (dy - vel[j + 1]) / (abs(dy) + m)
            ez = (dz - vel[j + 2]) / (abs(dz) + m)
            dv = sqrt(ex * ex + ey * ey + ez * ez)
            qx, qy, qz = pos_d[j], pos_d[j + 1], pos_d[j + 2]
            px, py, pz = pos[j], pos[j + 1], pos[j + 2]
            p = abs(sqrt(qx * qx + qy * qy + qz * qz) - sqrt(px * px + py * py + pz * pz))  # 4.2.6
            # issue 30: a non-finite or absurd input holds the output (signals.lowpass)
            if not (math.isfinite(dv) and abs(dv) <= MAX_SIGNAL):
                dv = dv_bar[i]
            elif a is not None:
                dv = signals.lowpass_update(dv_bar[i], dv, a)
            if not (math.isfinite(p) and abs(p) <= MAX_SIGNAL):
                p = dp[i]
            elif a is not None:
                p = signals.lowpass_update(dp[i], p, a)
            dv_bar[i] = dv
            dp[i] = p
            if rule(bool(alpha[i]), dv, p, eps_v[i], eps_p):
                bits |= 1 << i
        return bits


DETECTOR = core.Detector(
    name="thesis",
    doc="the thesis detector: ΔV̄ > ε_v ∧ ΔP > ε_p in stance (Sec. 4.2, SPEC §4)",
    params_type=Params,
    fields=FIELDS,
    inputs=schema.FOOT_KEYS,
    signals=signals_fn,
    flags=flags_fn,
    calibrate=calibrate_fn,
    soft_scales=soft_scales_fn,
    stream=Stream,
    outputs=outputs_fn,
    grid=(
        ("margin_m", (0.05, 0.1, 0.2, 0.3, 0.5, 1.0)),
        ("eps_v_percentile", (80.0, 85.0, 90.0, 93.0, 95.0, 97.0, 99.0)),
        ("eps_p", (0.0, 0.002, 0.005, 0.01, 0.02, 0.03)),
        ("lowpass_cutoff_hz", (5.0, 10.0, 20.0, 40.0, 100.0)),
    ),
    curve=(
        "eps_v_percentile",
        (50.0, 70.0, 80.0, 85.0, 88.0, 90.0, 92.0, 94.0, 95.0, 96.0, 97.0, 98.0, 99.0, 99.5, 99.9),
    ),  # fmt: skip
    thresholds=(("dv_bar", "eps_v"), ("dp", "eps_p")),
    cpp=core.CppTarget("ThesisParams", "ThesisDetector"),
)
