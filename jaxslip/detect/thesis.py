"""The thesis slip detector (Sec. 4.2, Algorithm 2), hard and soft: one family.

For each leg, per time step (SPEC §4):

* ΔV̄ (eq. 4.2.3) and ΔP (eq. 4.2.6) are computed and low-pass filtered
  (SPEC §10);
* ε_v (eq. 4.2.5) is ∞ in swing; in stance either an absolute per-leg value
  (``eps_v_mode="absolute"``, the runtime's way) or the p-th percentile of the
  leg's filtered stance ΔV̄ over the whole stream (``"percentile"``, the
  thesis's offline way; numpy's linear percentile);
* hard flag (eq. 4.2.4, 4.2.9): β = α ∧ (ΔV̄ > ε_v) ∧ (ΔP > ε_p);
* soft flag: β = α · σ((ΔV̄ − ε_v)/T) · σ((ΔP − ε_p)/T), temperature T. As
  T → 0 it tends to the hard flag.

Everything is written for one leg's sample stream (``detect_leg``);
``detect`` vmaps it over the four legs of one log. Batch over rollouts or
parameter sets with further ``jax.vmap``s (``PER_LEG_AXES`` tells which
parameter leaves are per leg). Hard and soft share ``DetectorParams``.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxslip.detect import signals

EPS_V_MODES = ("absolute", "percentile")
FORMS = ("hard", "soft")


class DetectorParams(NamedTuple):
    """Parameters of the thesis detector, shared by hard, soft and runtime.

    Attributes:
      margin_m: () margin m of eq. 4.2.3 [m/s], > 0.
      eps_v: (4,) absolute ΔV̄ thresholds LF, RF, LH, RH (``"absolute"`` mode);
        a scalar inside ``detect_leg``.
      eps_v_percentile: () p in (0, 100) (``"percentile"`` mode).
      eps_p: () ΔP threshold ε_p [m], >= 0.
      lowpass_cutoff_hz: () filter cut-off f_c [Hz]; ``inf`` = no filter.
      temperature: () T of the soft form (ignored by the hard form).
    """

    margin_m: jax.Array
    eps_v: jax.Array
    eps_v_percentile: jax.Array
    eps_p: jax.Array
    lowpass_cutoff_hz: jax.Array
    temperature: jax.Array


# in_axes of DetectorParams when vmapping a one-leg function over legs.
PER_LEG_AXES = DetectorParams(None, 0, None, None, None, None)


def make_params(
    margin_m=0.3,
    eps_v=(1.0, 1.0, 1.0, 1.0),
    eps_v_percentile=99.0,
    eps_p=0.03,
    lowpass_cutoff_hz=20.0,
    temperature=0.01,
    dtype=None,
) -> DetectorParams:
    """Builds ``DetectorParams`` as arrays (defaults: thesis crawl, sim; ε_v a placeholder).

    ``lowpass_cutoff_hz=None`` means no filter (stored as ``inf``).
    """
    dtype = dtype or jnp.result_type(float)
    cutoff = jnp.inf if lowpass_cutoff_hz is None else lowpass_cutoff_hz
    eps_v = jnp.broadcast_to(jnp.asarray(eps_v, dtype), (4,))
    return DetectorParams(
        *(
            jnp.asarray(v, dtype)
            for v in (margin_m, eps_v, eps_v_percentile, eps_p, cutoff, temperature)
        )
    )


class Detection(NamedTuple):
    """Detector output for one log (``detect``) or one leg (``detect_leg``: no leg axis).

    Attributes:
      slip: (T, 4) flags β: bool (hard) or in [0, 1] (soft).
      dv_bar: (T, 4) filtered ΔV̄.
      dp: (T, 4) filtered ΔP [m].
      eps_v: (4,) the ε_v used in stance.
    """

    slip: jax.Array
    dv_bar: jax.Array
    dp: jax.Array
    eps_v: jax.Array


def masked_percentile(x: jax.Array, mask: jax.Array, p: jax.Array) -> jax.Array:
    """p-th percentile of x over the samples where mask is true, numpy's linear method.

    Equals ``np.percentile(x[mask], p)``; continuous and differentiable almost
    everywhere in p and in x (gradients flow through the sort to the two
    order statistics it interpolates), so the soft form uses it as it is.

    Args:
      x: (T,) values.
      mask: (T,) bool, samples to include.
      p: () percentile in [0, 100].

    Returns:
      () the percentile; ``inf`` if no sample is masked in (ε_v = ∞: no flag).
    """
    n = jnp.sum(mask)
    xs = jnp.sort(jnp.where(mask, x, jnp.inf))
    q = jnp.asarray(p, x.dtype) / 100.0
    # numpy's virtual index for method="linear" (alpha = beta = 1): n q + (1 − q) − 1.
    virtual = n * q + (1.0 - q) - 1.0
    lo = jnp.clip(jnp.floor(virtual), 0, jnp.maximum(n - 1, 0))
    gamma = virtual - lo
    lo = lo.astype(jnp.int32)
    hi = jnp.minimum(lo + 1, jnp.maximum(n - 1, 0))
    a, b = xs[lo], jnp.where(n > 0, xs[hi], 0.0)
    a = jnp.where(n > 0, a, 0.0)
    diff = b - a
    value = jnp.where(gamma >= 0.5, b - diff * (1.0 - gamma), a + diff * gamma)
    return jnp.where(n > 0, value, jnp.inf)


def leg_signals(
    foot_pos_b: jax.Array,
    foot_vel_b: jax.Array,
    foot_pos_des_b: jax.Array,
    foot_vel_des_b: jax.Array,
    t: jax.Array,
    params: DetectorParams,
) -> tuple[jax.Array, jax.Array]:
    """Filtered ΔV̄ and ΔP of one leg's stream.

    Args:
      foot_pos_b: (T, 3) actual foot position in B [m].
      foot_vel_b: (T, 3) actual foot velocity in B [m/s].
      foot_pos_des_b: (T, 3) desired foot position in B [m].
      foot_vel_des_b: (T, 3) desired foot velocity in B [m/s].
      t: (T,) time stamps [s].
      params: ``DetectorParams`` (margin_m and lowpass_cutoff_hz are used).

    Returns:
      (dv_bar (T,), dp (T,)) after the low-pass filter (SPEC §10).
    """
    dv = signals.scaled_velocity_deviation(foot_vel_des_b, foot_vel_b, params.margin_m)
    dp = signals.position_deviation(foot_pos_des_b, foot_pos_b)
    filtered = signals.lowpass(jnp.stack([dv, dp], axis=-1), t, params.lowpass_cutoff_hz)
    return filtered[:, 0], filtered[:, 1]


def detect_leg(
    foot_pos_b: jax.Array,
    foot_vel_b: jax.Array,
    foot_pos_des_b: jax.Array,
    foot_vel_des_b: jax.Array,
    contact: jax.Array,
    t: jax.Array,
    params: DetectorParams,
    *,
    form: str = "hard",
    eps_v_mode: str = "absolute",
) -> Detection:
    """The thesis detector on one leg's stream (Algorithm 2; eq. 4.2.3–4.2.9).

    Args:
      foot_pos_b: (T, 3) actual foot position in B [m].
      foot_vel_b: (T, 3) actual foot velocity in B [m/s].
      foot_pos_des_b: (T, 3) desired foot position in B [m].
      foot_vel_des_b: (T, 3) desired foot velocity in B [m/s].
      contact: (T,) contact status α (bool, or in [0, 1] for the soft form).
      t: (T,) strictly increasing time stamps [s].
      params: ``DetectorParams`` with a scalar ``eps_v`` (this leg's).
      form: ``"hard"`` (bool flags) or ``"soft"`` (flags in [0, 1]); static.
      eps_v_mode: ``"absolute"`` (params.eps_v) or ``"percentile"`` (the
        params.eps_v_percentile-th percentile of this stream's filtered stance
        ΔV̄); static.

    Returns:
      ``Detection`` with (T,) slip, dv_bar, dp and a scalar eps_v.
    """
    if form not in FORMS:
        raise ValueError(f"form must be one of {FORMS}, got {form!r}")
    if eps_v_mode not in EPS_V_MODES:
        raise ValueError(f"eps_v_mode must be one of {EPS_V_MODES}, got {eps_v_mode!r}")
    dv_bar, dp = leg_signals(foot_pos_b, foot_vel_b, foot_pos_des_b, foot_vel_des_b, t, params)
    if eps_v_mode == "percentile":
        stance = contact if contact.dtype == jnp.bool_ else contact > 0.5
        eps_v = masked_percentile(dv_bar, stance, params.eps_v_percentile)
    else:
        eps_v = jnp.asarray(params.eps_v, dv_bar.dtype)
    eps_p = jnp.asarray(params.eps_p, dp.dtype)
    if form == "hard":
        slip = contact.astype(bool) & (dv_bar > eps_v) & (dp > eps_p)
    else:
        temp = jnp.asarray(params.temperature, dv_bar.dtype)
        slip = (
            contact.astype(dv_bar.dtype)
            * jax.nn.sigmoid((dv_bar - eps_v) / temp)
            * jax.nn.sigmoid((dp - eps_p) / temp)
        )
    return Detection(slip, dv_bar, dp, eps_v)


def detect(
    foot_pos_b: jax.Array,
    foot_vel_b: jax.Array,
    foot_pos_des_b: jax.Array,
    foot_vel_des_b: jax.Array,
    contact: jax.Array,
    t: jax.Array,
    params: DetectorParams,
    *,
    form: str = "hard",
    eps_v_mode: str = "absolute",
) -> Detection:
    """The thesis detector on one log: ``detect_leg`` vmapped over the 4 legs.

    Args:
      foot_pos_b: (T, 4, 3) actual foot positions in B [m].
      foot_vel_b: (T, 4, 3) actual foot velocities in B [m/s].
      foot_pos_des_b: (T, 4, 3) desired foot positions in B [m].
      foot_vel_des_b: (T, 4, 3) desired foot velocities in B [m/s].
      contact: (T, 4) contact status α.
      t: (T,) time stamps [s].
      params: ``DetectorParams`` with eps_v (4,).
      form: ``"hard"`` or ``"soft"``, as in ``detect_leg`` (static).
      eps_v_mode: ``"absolute"`` or ``"percentile"``, as in ``detect_leg`` (static).

    Returns:
      ``Detection`` with (T, 4) slip, dv_bar, dp and eps_v (4,).
    """

    def one_leg(pos, vel, pos_des, vel_des, alpha, p):
        return detect_leg(pos, vel, pos_des, vel_des, alpha, t, p, form=form, eps_v_mode=eps_v_mode)

    return jax.vmap(
        one_leg,
        in_axes=(1, 1, 1, 1, 1, PER_LEG_AXES),
        out_axes=Detection(1, 1, 1, 0),
    )(foot_pos_b, foot_vel_b, foot_pos_des_b, foot_vel_des_b, contact, params)
