"""The tuned parameters, constrained ↔ unconstrained.

The tuner works on four unconstrained reals (``Unconstrained``) that map
smoothly and one-to-one onto the detector's constrained parameters
(``Tunable``, SPEC §4, §10):

* margin m > 0 [m/s]:                 m = softplus(u_m) + M_MIN
* percentile p ∈ (0, 100):            p = 100 σ(u_p)
* ε_p ≥ 0 [m]:                        ε_p = softplus(u_ε)
* cut-off f_c ∈ (F_MIN, F_MAX) [Hz]:  log f_c = log F_MIN + (log F_MAX − log F_MIN) σ(u_f)

(σ is the logistic function.) The cut-off is bounded above because at 1 kHz
sampling a first-order filter with f_c ≫ 100 Hz is already almost "no
filter" (gain a → 1), and below because f_c → 0 freezes the filter.
The absolute ε_v is not tuned directly: it is calibrated as the p-th
percentile of the stance ΔV̄ (SPEC §4), so p carries it.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

M_MIN = 1e-3  # smallest margin m [m/s]
F_MIN_HZ = 1.0  # cut-off bounds [Hz]
F_MAX_HZ = 500.0


class Tunable(NamedTuple):
    """The detector parameters the tuner optimises (constrained; SPEC §10 names).

    Attributes:
      margin_m: () m of eq. 4.2.3 [m/s], > 0.
      eps_v_percentile: () p in (0, 100), the percentile that calibrates ε_v (eq. 4.2.5).
      eps_p: () ΔP threshold ε_p [m], >= 0 (eq. 4.2.9).
      lowpass_cutoff_hz: () filter cut-off f_c [Hz] in (F_MIN_HZ, F_MAX_HZ).
    """

    margin_m: jax.Array
    eps_v_percentile: jax.Array
    eps_p: jax.Array
    lowpass_cutoff_hz: jax.Array


class Unconstrained(NamedTuple):
    """Unconstrained reals that ``to_constrained`` maps onto ``Tunable`` (same order)."""

    u_margin: jax.Array
    u_percentile: jax.Array
    u_eps_p: jax.Array
    u_cutoff: jax.Array


def _softplus_inv(y):
    # log(exp(y) - 1), stable for large y
    return y + jnp.log(-jnp.expm1(-y))


def to_constrained(u: Unconstrained) -> Tunable:
    """Maps unconstrained reals onto valid detector parameters (module docstring)."""
    log_lo, log_hi = jnp.log(F_MIN_HZ), jnp.log(F_MAX_HZ)
    return Tunable(
        margin_m=jax.nn.softplus(u.u_margin) + M_MIN,
        eps_v_percentile=100.0 * jax.nn.sigmoid(u.u_percentile),
        eps_p=jax.nn.softplus(u.u_eps_p),
        lowpass_cutoff_hz=jnp.exp(log_lo + (log_hi - log_lo) * jax.nn.sigmoid(u.u_cutoff)),
    )


def to_unconstrained(p: Tunable) -> Unconstrained:
    """Inverse of ``to_constrained``.

    ε_p = 0 and values on the bounds have no finite pre-image; they are
    clipped just inside (ε_p to 1e-6 m, p to [1e-4, 100 − 1e-4], f_c to 0.1 %
    inside its bounds).
    """
    dtype = jnp.result_type(float)
    margin = jnp.maximum(jnp.asarray(p.margin_m, dtype) - M_MIN, 1e-6)
    q = jnp.clip(jnp.asarray(p.eps_v_percentile, dtype) / 100.0, 1e-6, 1.0 - 1e-6)
    eps_p = jnp.maximum(jnp.asarray(p.eps_p, dtype), 1e-6)
    log_lo, log_hi = jnp.log(F_MIN_HZ), jnp.log(F_MAX_HZ)
    f = jnp.asarray(p.lowpass_cutoff_hz, dtype)
    s = jnp.clip((jnp.log(f) - log_lo) / (log_hi - log_lo), 1e-3, 1.0 - 1e-3)
    return Unconstrained(
        u_margin=_softplus_inv(margin),
        u_percentile=jnp.log(q) - jnp.log1p(-q),
        u_eps_p=_softplus_inv(eps_p),
        u_cutoff=jnp.log(s) - jnp.log1p(-s),
    )


def make_tunable(margin_m=0.3, eps_v_percentile=99.0, eps_p=0.03, lowpass_cutoff_hz=20.0):
    """``Tunable`` as float arrays (defaults: the thesis's crawl values, 20 Hz filter)."""
    dtype = jnp.result_type(float)
    return Tunable(
        *(jnp.asarray(v, dtype) for v in (margin_m, eps_v_percentile, eps_p, lowpass_cutoff_hz))
    )


def as_floats(p: Tunable) -> dict[str, float]:
    """``Tunable`` as a dict of Python floats (SPEC §10 names), for reports and JSON."""
    return {k: float(v) for k, v in p._asdict().items()}
