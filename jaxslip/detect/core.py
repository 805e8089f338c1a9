"""The detector protocol: every slip detector is one small record of pure functions.

As optax's ``GradientTransformation`` is a NamedTuple of two functions, a
``Detector`` is a NamedTuple of the functions and metadata that the tuner,
evaluation, sweeps, the runtime and the command line need — and nothing else
of a detector is known to them:

* ``params_type`` and ``fields``: the parameter pytree (a NamedTuple of
  arrays, one type for the hard, soft and runtime forms) and one ``Param``
  per field: its config name, unit, default, shape (scalar or per leg),
  valid range (config validation) and how the tuner sees it (a
  ``Positive``, ``Interval`` or ``LogInterval`` map from an unconstrained
  real; ``None``: not tuned). ``calibrated`` fields are set by ``calibrate``.
* ``inputs``: the log arrays it reads besides ``t`` and ``contact``
  (SPEC §10/§11 names); a log without one is refused naming the key.
  ``optional_inputs``: arrays it reads where a log has them (e.g. the
  estimator's ``contact_force_ratio``, there where contact was estimated from
  torques); without them it behaves as before they existed.
* ``signals(log, params, carry=None, temperature=None) -> (signals, carry)``:
  the causal signals of one log (T samples, all legs). ``carry`` resumes a
  previous call, so a long log runs in chunks and gives the same result as
  one call. The signals hold ``contact`` (the α the rule reads) and whatever
  the rule compares. ``temperature`` is the same value ``flags`` gets: a
  detector whose signals hold a comparison (the estimator's innovation gate)
  softens it with its share of the temperatures; others ignore it.
* ``flags(signals, params, temperature=None, carry=None) -> (flags, carry)``:
  the detector's rule, written once with ``greater`` and ``all_of``:
  ``temperature=None`` gives the hard (bool) flags, a value (a scalar, or one
  per comparison, see ``soft_scales``) the soft relaxation in [0, 1] (each
  a > b becomes σ((a − b)/T), each ∧ a product). As T → 0 soft → hard.
* ``calibrate(signals, params) -> params``: fills the ``calibrated`` fields
  from signals with leading axes (N, T) pooled over rollouts (e.g. the
  thesis's ε_v as a percentile of stance ΔV̄); the identity for detectors
  without calibrated fields. Differentiable where the tuner needs it.
* ``soft_scales(signals, stance, params) -> (K,)``: a data scale per
  comparison of the rule, so that one relative temperature fits all K.
* ``stream(params) -> stepper``: the hard detector one sample at a time, in
  plain Python floats (a jitted call costs more than the whole step); the
  stepper has ``step(sample) -> int`` (the four flags as bits, LF = bit 0)
  and ``reset()``, and gives the flags of the batch path
  (``jaxslip.detect.runtime.StreamingDetector`` wraps it for users).
* ``outputs(signals) -> dict``: the signals ``jaxslip detect --out`` writes.
* ``grid``: default values per field for the tuning report's grid search;
  ``curve``: (field, values) swept for the report's precision–recall curve;
  ``thresholds``: (output signal, parameter field) pairs the figures draw;
  ``operating_grid``: (field, values) the event-level operating-point search
  ranges over after tuning (``jaxslip.tune.operating``): fields that only
  ``flags`` reads (the signals are computed once); a per-leg field's values
  are its legs' mean, the tuned legs' ratios kept.
* ``cpp``: the detector's C++ twin in ``jaxslip/detect/cpp/jaxslip_detector.hpp.in``
  (``CppTarget``: its parameter struct and class), or None: not exportable. The
  stepper of an exportable detector has ``cpp_constants() -> dict``, the struct's
  fields in order, as the stepper's own doubles (``jaxslip.detect.export_cpp`` writes
  them).

The registry (``jaxslip.detect.registry``) maps names to detectors; adding a
detector is one file that builds its ``Detector`` and one registry line.
"""

import functools
import math
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip.errors import InputError
from jaxslip.schema import NUM_LEGS

# ----------------------------------------------------------------------------- rules


def greater(a, b, temperature=None):
    """A > b (hard, temperature None) or σ((a − b) / T) (soft), one code path.

    Works on JAX/numpy arrays and on Python floats (the streaming steppers).
    """
    if temperature is None:
        return a > b
    return jax.nn.sigmoid((a - b) / temperature)


def all_of(*terms, soft: bool = False):
    """Conjunction of flags: ``&`` (hard) or the product (soft relaxation), left to right."""
    return functools.reduce(operator.mul if soft else operator.and_, terms)


def any_of(*terms, soft: bool = False):
    """Disjunction of flags: ``|`` (hard) or the probabilistic sum 1 − Π(1 − x) (soft)."""
    if not soft:
        return functools.reduce(operator.or_, terms)
    return 1.0 - functools.reduce(operator.mul, [1.0 - x for x in terms])


def temperatures(temperature, k: int):
    """The K per-comparison temperatures of ``temperature`` (None stays None: hard)."""
    if temperature is None:
        return (None,) * k
    t = jnp.broadcast_to(jnp.asarray(temperature), (k,))
    return tuple(t[i] for i in range(k))


# ------------------------------------------------------------------------ parameters


class Positive(NamedTuple):
    """x = softplus(u) + offset, x > offset (e.g. a margin, a threshold)."""

    offset: float = 0.0

    def forward(self, u):
        """The parameter value x of the unconstrained real u."""
        return jax.nn.softplus(u) + self.offset

    def inverse(self, x):
        """The unconstrained real u of x (x on the bound is moved 1e-6 inside)."""
        y = jnp.maximum(x - self.offset, 1e-6)
        return y + jnp.log(-jnp.expm1(-y))  # softplus⁻¹, stable for large y


class Interval(NamedTuple):
    """x = low + (high − low) σ(u), x ∈ (low, high) (e.g. a percentile)."""

    low: float
    high: float

    def forward(self, u):
        """The parameter value x of the unconstrained real u."""
        return self.low + (self.high - self.low) * jax.nn.sigmoid(u)

    def inverse(self, x):
        """The unconstrained real u of x (clipped to 1e-6 of the interval inside the bounds)."""
        q = jnp.clip((x - self.low) / (self.high - self.low), 1e-6, 1.0 - 1e-6)
        return jnp.log(q) - jnp.log1p(-q)


class LogInterval(NamedTuple):
    """log x = log low + (log high − log low) σ(u), x ∈ (low, high) (e.g. a cut-off)."""

    low: float
    high: float

    def forward(self, u):
        """The parameter value x of the unconstrained real u."""
        lo, hi = math.log(self.low), math.log(self.high)
        return jnp.exp(lo + (hi - lo) * jax.nn.sigmoid(u))

    def inverse(self, x):
        """The unconstrained real u of x (clipped to 0.1 % of the log range inside the bounds)."""
        lo, hi = math.log(self.low), math.log(self.high)
        s = jnp.clip((jnp.log(x) - lo) / (hi - lo), 1e-3, 1.0 - 1e-3)
        return jnp.log(s) - jnp.log1p(-s)


Transform = Positive | Interval | LogInterval


@dataclass(frozen=True)
class Param:
    """One detector parameter: config field, default, range, and how it is tuned.

    Attributes:
      name: field name in the parameter pytree and in the config's ``params``.
      doc: meaning and unit, for documentation and ``--help``.
      default: default value (a number; per-leg fields broadcast it to 4).
      per_leg: (4,) values LF, RF, LH, RH instead of one.
      low, high: valid range (None: unbounded); ``low_open``/``high_open``
        say whether the bound itself is excluded.
      nullable: the config may hold ``null`` (stored as ``inf``; e.g. "no filter").
      transform: the tuner's map from an unconstrained real (None: not tuned).
      calibrated: set by the detector's ``calibrate`` from data, not tuned.
      calibrates: the calibration reads it (e.g. the percentile p behind ε_v),
        so with fixed calibrated fields it has no effect.
      optional: a config may omit it; it then takes ``default``, which must be
        the detector's behaviour before the field existed (older configs load
        unchanged).
    """

    name: str
    doc: str
    default: float
    per_leg: bool = False
    low: float | None = None
    high: float | None = None
    low_open: bool = True
    high_open: bool = True
    nullable: bool = False
    transform: Transform | None = None
    calibrated: bool = False
    calibrates: bool = False
    optional: bool = False

    @property
    def shape(self) -> tuple[int, ...]:
        """() or (4,): the field's array shape."""
        return (NUM_LEGS,) if self.per_leg else ()


class CppTarget(NamedTuple):
    """A detector's twin in the C++ template (``jaxslip.detect.export_cpp``).

    Attributes:
      params_struct: the parameter struct the export initialises with the stepper's
        ``cpp_constants()`` (e.g. ``"ThesisParams"``).
      detector_class: the class that runs them (e.g. ``"ThesisDetector"``).
    """

    params_struct: str
    detector_class: str


class Detector(NamedTuple):
    """A slip detector (module docstring). Hashable: pass it to ``jax.jit`` as static."""

    name: str
    doc: str
    params_type: type
    fields: tuple[Param, ...]
    inputs: tuple[str, ...]
    signals: Callable
    flags: Callable
    calibrate: Callable
    soft_scales: Callable
    stream: Callable
    outputs: Callable
    grid: tuple[tuple[str, tuple[float, ...]], ...] = ()
    curve: tuple[str, tuple[float, ...]] | None = None
    thresholds: tuple[tuple[str, str], ...] = ()
    optional_inputs: tuple[str, ...] = ()
    operating_grid: tuple[tuple[str, tuple[float, ...]], ...] = ()
    cpp: CppTarget | None = None


def no_calibration(signals, params):
    """``Detector.calibrate`` of a detector without calibrated fields."""
    del signals
    return params


def field(det: Detector, name: str) -> Param:
    """The ``Param`` called ``name`` of ``det`` (KeyError if none)."""
    for p in det.fields:
        if p.name == name:
            return p
    raise KeyError(f"detector {det.name!r} has no parameter {name!r}")


def tunable_names(det: Detector) -> tuple[str, ...]:
    """Fields the tuner optimises (those with a transform), in field order."""
    return tuple(p.name for p in det.fields if p.transform is not None and not p.calibrated)


def scalar_names(det: Detector) -> tuple[str, ...]:
    """Scalar, non-calibrated fields: what a sweep grid ranges over by default."""
    return tuple(p.name for p in det.fields if not p.per_leg and not p.calibrated)


def make_params(det: Detector, dtype=None, **values) -> Any:
    """Parameters of ``det`` as arrays: defaults, overridden by ``values``.

    ``None`` for a nullable field means ``inf`` (e.g. no filter); per-leg fields
    accept one number or four.
    """
    dtype = dtype or jnp.result_type(float)
    unknown = set(values) - {p.name for p in det.fields}
    if unknown:
        raise KeyError(f"detector {det.name!r} has no parameter(s) {sorted(unknown)}")
    out = {}
    for p in det.fields:
        v = values.get(p.name, p.default)
        if v is None:
            v = math.inf
        out[p.name] = jnp.broadcast_to(jnp.asarray(v, dtype), p.shape)
    return det.params_type(**out)


def astype(params, dtype) -> Any:
    """``params`` with every leaf cast to ``dtype``."""
    return jax.tree.map(lambda x: jnp.asarray(x, dtype), params)


def to_unconstrained(det: Detector, params) -> dict[str, jax.Array]:
    """The tuner's unconstrained reals of ``params``' tunable fields (``tunable_names``)."""
    return {n: field(det, n).transform.inverse(getattr(params, n)) for n in tunable_names(det)}


def to_constrained(det: Detector, u: Mapping[str, jax.Array], base) -> Any:
    """``base`` with its tunable fields mapped from the unconstrained reals ``u``."""
    return base._replace(**{n: field(det, n).transform.forward(x) for n, x in u.items()})


def as_floats(det: Detector, params) -> dict[str, Any]:
    """Parameters as JSON-ready Python values (config ``params``; inf of nullable → None)."""
    out = {}
    for p in det.fields:
        x = np.asarray(getattr(params, p.name), np.float64)
        v = [float(e) for e in x] if p.per_leg else float(x)
        if p.nullable and not p.per_leg and math.isinf(v):
            v = None
        out[p.name] = v
    return out


def _number(value, source: str, key: str, p: Param) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(source, key, f"must be a number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(source, key, f"must be finite, got {value}")
    lo, hi = p.low, p.high
    if lo is not None and (value <= lo if p.low_open else value < lo):
        raise InputError(source, key, f"must be {'>' if p.low_open else '>='} {lo:g}, got {value}")
    if hi is not None and (value >= hi if p.high_open else value > hi):
        raise InputError(source, key, f"must be {'<' if p.high_open else '<='} {hi:g}, got {value}")
    return value


def params_from_json(det: Detector, obj: Any, source: str, prefix: str = "params") -> Any:
    """Validates a config's ``params`` object (presence, type, range, 4 values per leg).

    Args:
      det: the detector.
      obj: the parsed JSON value.
      source: the file name, for messages.
      prefix: how the fields are named in messages (``params.margin_m``; None:
        by their own names, for schema-1 configs whose fields are top level).

    Returns:
      The detector's parameter pytree of float64 numpy values.

    Raises:
      InputError: naming ``source`` and the field.
    """
    if not isinstance(obj, dict):
        raise InputError(source, prefix, "must be a JSON object")
    names = {p.name for p in det.fields}
    for key in obj:
        if key not in names:
            raise InputError(source, f"{prefix}.{key}", f"unknown field of detector {det.name!r}")
    out = {}
    for p in det.fields:
        key = f"{prefix}.{p.name}" if prefix else p.name
        if p.name not in obj and p.optional:
            out[p.name] = np.full(p.shape, p.default, np.float64)
            continue
        if p.name not in obj:
            raise InputError(
                source, key, "missing" + (" (use null for none)" if p.nullable else "")
            )
        value = obj[p.name]
        if p.per_leg:
            if not isinstance(value, list) or len(value) != NUM_LEGS:
                raise InputError(source, key, "must be a list of 4 numbers (LF, RF, LH, RH)")
            out[p.name] = np.array(
                [_number(v, source, f"{key}[{i}]", p) for i, v in enumerate(value)]
            )
        elif value is None and p.nullable:
            out[p.name] = np.float64(math.inf)
        else:
            out[p.name] = np.float64(_number(value, source, key, p))
    return det.params_type(**out)


# ---------------------------------------------------------------------- running


#: How a log can provide a key it lacks (for the message of ``check_inputs``).
_HOW = {
    "contact": "give contact_*, or q, qd and tau to estimate it from the joint torques",
    "foot_pos_b": "give it, or the measured joint angles q",
    "foot_vel_b": "give it, or the measured joints q and qd",
    "foot_pos_des_b": "give it, or the desired joint angles q_des",
    "foot_vel_des_b": "give it, or the desired joints q_des and qd_des",
    "gravity_b": "give it, the attitude base_quat_w, or the accelerometer imu_acc_b",
}


def check_inputs(det: Detector, log: Mapping[str, Any], source: str) -> None:
    """Raises ``InputError`` naming the first input ``det`` needs that ``log`` lacks.

    Only what the detector reads is required (``det.inputs``, besides ``t`` and
    ``contact``): a log of measured joints and IMU alone serves the estimator.
    """
    for key in ("t", "contact", *det.inputs):
        if key not in log:
            how = f"; {_HOW[key]}" if key in _HOW else ""
            raise InputError(source, key, f"missing (detector {det.name!r} needs it{how})")


def all_inputs(det: Detector) -> tuple[str, ...]:
    """What a dataset loader should give ``det``: its inputs, then its optional inputs."""
    return (*det.inputs, *det.optional_inputs)


def input_keys(det: Detector, log: Mapping[str, Any]) -> tuple[str, ...]:
    """The keys ``det`` reads of ``log``: ``t``, ``contact``, its inputs, optional ones present."""
    return ("t", "contact", *det.inputs, *(k for k in det.optional_inputs if k in log))


def log_of(det: Detector, log: Mapping[str, Any]) -> dict[str, Any]:
    """The arrays of ``log`` that ``det`` reads (``input_keys``)."""
    return {k: log[k] for k in input_keys(det, log)}


def run(det: Detector, log: Mapping[str, Any], params, temperature=None):
    """Signals and flags of one log in one call: ``(signals, flags)``."""
    signals, _ = det.signals(log, params, None, temperature)
    flags, _ = det.flags(signals, params, temperature)
    return signals, flags


def batch_signals(det: Detector, t, log: Mapping[str, Any], params, temperature=None):
    """``det.signals`` vmapped over a leading rollout axis of ``log`` (``t`` shared)."""

    def one(lg):
        return det.signals({**lg, "t": t}, params, None, temperature)[0]

    return jax.vmap(one)(dict(log))


def batch_flags(det: Detector, signals, params, temperature=None):
    """``det.flags`` vmapped over a leading rollout axis of ``signals``."""
    return jax.vmap(lambda s: det.flags(s, params, temperature)[0])(signals)


# ---------------------------------------------------------------- streaming helpers


def flat(x) -> list:
    """A (4, 3) array or nested sequence as a flat list of 12 Python floats."""
    if hasattr(x, "ravel"):
        return x.ravel().tolist()
    return [float(c) for row in x for c in row]


def stream_gain(stepper, t: float):
    """SPEC §10 filter gain a = dt / (RC + dt) of a streaming stepper's new sample at ``t``.

    Reads and updates ``stepper._t`` (previous time stamp, None at the start) and
    reads ``stepper._rc`` (RC [s], None: no filter). Returns None where y = x
    (first sample, or no filter).

    Raises:
      InputError: ``t`` does not increase.
    """
    prev, rc = stepper._t, stepper._rc
    stepper._t = t
    if prev is None or rc is None:
        return None
    dt = t - prev
    if not dt > 0.0:
        stepper._t = prev
        raise InputError("stream", "t", f"not increasing ({t} after {prev})")
    return dt / (rc + dt)
