"""The hard-threshold runtime: config (schema v1), batch detector, streaming detector.

* ``load_config`` / ``validate_config`` / ``save_config``: the SPEC §10 JSON
  config. Every field is checked for presence, type and range (4 values for
  ``eps_v``); unknown fields and unknown ``schema_version`` are rejected.
  Problems raise ``InputError`` naming the file and field.
* ``detect_log``: the hard thesis detector over a whole log, in float64, as
  a jit-compiled kernel run over chunks of ``CHUNK`` samples with the filter
  state carried across (same equations and flags as one ``thesis.detect``
  call; per-sample cost no longer grows with the log's length).
* ``StreamingDetector``: the same detector one sample at a time, holding the
  filter state, for a 1 kHz control loop. It is plain Python float (float64)
  arithmetic: a jitted call costs more in dispatch than the whole step (see
  BENCHMARKS.md). It gives the same flags as ``detect_log`` with
  ``eps_v_mode="config"`` on the same data; the filtered signals agree to a
  few ulp (XLA fuses multiply-adds into FMAs, Python does not), so a flag could
  only differ if a signal sat within ~1e-15 (relative) of its threshold.
  Float64 is kept on both sides on purpose: in float32 the two paths would
  differ by ~1e-7 relative, so flags near a threshold could differ, and long
  logs' time stamps need float64 for dt anyway.
"""

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip import data
from jaxslip.detect import signals, thesis
from jaxslip.errors import InputError

SCHEMA_VERSION = 1
EPS_V_MODES = ("config", "percentile")
NUM_LEGS = 4
FOOT_KEYS = ("foot_pos_b", "foot_vel_b", "foot_pos_des_b", "foot_vel_des_b")


@dataclass(frozen=True)
class Config:
    """A validated detector config (SPEC §10, schema version 1).

    Attributes:
      margin_m: m of eq. 4.2.3 [m/s], > 0.
      eps_v: absolute ΔV̄ thresholds (LF, RF, LH, RH), each > 0.
      eps_v_percentile: p used to calibrate eps_v, in (0, 100).
      eps_p: ΔP threshold [m], >= 0.
      lowpass_cutoff_hz: filter cut-off [Hz], > 0, or None (no filter).
      contact_f_min: GRF threshold [N] when contact is estimated, > 0.
      provenance: free-form record (data, seed, metrics, versions).
      schema_version: always 1.
    """

    margin_m: float
    eps_v: tuple[float, float, float, float]
    eps_v_percentile: float
    eps_p: float
    lowpass_cutoff_hz: float | None
    contact_f_min: float
    provenance: dict = field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION

    def to_params(self, dtype=None) -> thesis.DetectorParams:
        """The config as ``DetectorParams`` (temperature 0: hard use only)."""
        return thesis.make_params(
            margin_m=self.margin_m,
            eps_v=self.eps_v,
            eps_v_percentile=self.eps_v_percentile,
            eps_p=self.eps_p,
            lowpass_cutoff_hz=self.lowpass_cutoff_hz,
            temperature=0.0,
            dtype=dtype,
        )

    def to_json(self) -> dict[str, Any]:
        """The config as the SPEC §10 JSON object."""
        return {
            "schema_version": self.schema_version,
            "margin_m": self.margin_m,
            "eps_v": list(self.eps_v),
            "eps_v_percentile": self.eps_v_percentile,
            "eps_p": self.eps_p,
            "lowpass_cutoff_hz": self.lowpass_cutoff_hz,
            "contact_f_min": self.contact_f_min,
            "provenance": self.provenance,
        }


def _number(source, obj, key, *, low=None, high=None, low_open=True, high_open=True) -> float:
    if key not in obj:
        raise InputError(source, key, "missing")
    value = obj[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(source, key, f"must be a number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(source, key, f"must be finite, got {value}")
    if low is not None and (value <= low if low_open else value < low):
        raise InputError(source, key, f"must be {'>' if low_open else '>='} {low}, got {value}")
    if high is not None and (value >= high if high_open else value > high):
        raise InputError(source, key, f"must be {'<' if high_open else '<='} {high}, got {value}")
    return value


_FIELDS = (
    "schema_version",
    "margin_m",
    "eps_v",
    "eps_v_percentile",
    "eps_p",
    "lowpass_cutoff_hz",
    "contact_f_min",
    "provenance",
)


def validate_config(obj: Any, source: str = "config") -> Config:
    """Validates a parsed SPEC §10 config object.

    Args:
      obj: the parsed JSON value.
      source: the file name, for error messages.

    Returns:
      The ``Config``.

    Raises:
      InputError: naming ``source`` and the offending field.
    """
    if not isinstance(obj, dict):
        raise InputError(source, None, "config must be a JSON object")
    if "schema_version" not in obj:
        raise InputError(source, "schema_version", "missing")
    version = obj["schema_version"]
    if isinstance(version, bool) or not isinstance(version, int) or version != SCHEMA_VERSION:
        raise InputError(
            source, "schema_version", f"unknown version {version!r} (this jaxslip reads 1)"
        )
    for key in obj:
        if key not in _FIELDS:
            raise InputError(source, key, "unknown field")
    margin_m = _number(source, obj, "margin_m", low=0.0)
    if "eps_v" not in obj:
        raise InputError(source, "eps_v", "missing")
    eps_v = obj["eps_v"]
    if not isinstance(eps_v, list) or len(eps_v) != NUM_LEGS:
        raise InputError(source, "eps_v", "must be a list of 4 numbers (LF, RF, LH, RH)")
    eps_v = tuple(
        _number(source, {f"eps_v[{i}]": v}, f"eps_v[{i}]", low=0.0) for i, v in enumerate(eps_v)
    )
    percentile = _number(source, obj, "eps_v_percentile", low=0.0, high=100.0)
    eps_p = _number(source, obj, "eps_p", low=0.0, low_open=False)
    if "lowpass_cutoff_hz" not in obj:
        raise InputError(source, "lowpass_cutoff_hz", "missing (use null for no filter)")
    cutoff = (
        None
        if obj["lowpass_cutoff_hz"] is None
        else _number(source, obj, "lowpass_cutoff_hz", low=0.0)
    )
    f_min = _number(source, obj, "contact_f_min", low=0.0)
    if "provenance" not in obj:
        raise InputError(source, "provenance", "missing")
    if not isinstance(obj["provenance"], dict):
        raise InputError(source, "provenance", "must be a JSON object")
    return Config(margin_m, eps_v, percentile, eps_p, cutoff, f_min, dict(obj["provenance"]))


def load_config(path: str | os.PathLike) -> Config:
    """Reads and validates a config file (SPEC §10 JSON, schema version 1).

    Raises:
      InputError: unreadable file, invalid JSON, or an invalid field.
    """
    try:
        with open(path, encoding="utf-8") as f:
            obj = json.load(f)
    except OSError as err:
        raise InputError(str(path), None, f"cannot read config: {err.strerror or err}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(str(path), None, f"not valid JSON: {err}") from None
    return validate_config(obj, str(path))


def save_config(config: Config, path: str | os.PathLike) -> None:
    """Validates ``config`` and writes it as JSON, atomically (temp file + rename)."""
    obj = config.to_json()
    validate_config(obj, os.fspath(path))
    text = json.dumps(obj, indent=2, allow_nan=False) + "\n"
    data.atomic_write_bytes(path, lambda f: f.write(text.encode("utf-8")))


# detect_log runs the log in chunks of at most CHUNK samples (a power of two:
# short logs are padded up to the next power of two, so few shapes compile).
# Per-chunk buffers stay small and are reused between calls; one XLA call over
# a whole 10-minute log allocated ~150 MB of fresh temporaries per call, and
# their first-touch page faults made long logs ~2× slower per sample.
CHUNK = 8192


def _chunk_kernel(pos, vel, pos_des, vel_des, contact, dt, state, first, params):
    """Hard detector on one chunk, continuing the filter from ``state`` (4, 2).

    Same equations as ``thesis.detect(form="hard", eps_v_mode="absolute")``:
    ΔV̄ (eq. 4.2.3), ΔP (eq. 4.2.6), SPEC §10 filter, β = α ∧ (ΔV̄ > ε_v) ∧
    (ΔP > ε_p) (eq. 4.2.4, 4.2.9); the time axis leads, legs second.
    """
    dv = signals.scaled_velocity_deviation(vel_des, vel, params.margin_m)  # (N, 4)
    dp = signals.position_deviation(pos_des, pos)
    x = jnp.stack([dv, dp], axis=-1)  # (N, 4, 2)
    a = signals.lowpass_gain(dt, params.lowpass_cutoff_hz)
    # First chunk: y_{-1} = x_0, so y_0 = x_0 + a_0 (x_0 − x_0) = x_0 exactly.
    y_prev = jnp.where(first, x[0], state)
    y = signals.filter_recurrence(x, a[:, None, None], y_prev, "scan")
    y = jnp.where(jnp.isinf(params.lowpass_cutoff_hz), x, y)  # no filter: y = x
    dv_bar, dp_bar = y[..., 0], y[..., 1]
    slip = contact & (dv_bar > params.eps_v) & (dp_bar > params.eps_p)
    return slip, dv_bar, dp_bar, y[-1]


_chunk_jit = jax.jit(_chunk_kernel)


def _check_log(log: Mapping[str, np.ndarray], source: str) -> int:
    for key in ("t", "contact", *FOOT_KEYS):
        if key not in log:
            raise InputError(source, key, "missing")
    t = np.asarray(log["t"])
    if t.ndim != 1 or t.shape[0] < 2:
        raise InputError(source, "t", f"must be (T,) with T >= 2, got shape {t.shape}")
    n = t.shape[0]
    if not np.all(np.diff(t) > 0):
        raise InputError(source, "t", "must be strictly increasing")
    for key in FOOT_KEYS:
        if np.shape(log[key]) != (n, 4, 3):
            raise InputError(source, key, f"must have shape ({n}, 4, 3), got {np.shape(log[key])}")
    if np.shape(log["contact"]) != (n, 4):
        raise InputError(source, "contact", f"must have shape ({n}, 4)")
    return n


def detect_log(
    log: Mapping[str, np.ndarray],
    config: Config,
    eps_v_mode: str = "config",
    source: str = "log",
) -> dict[str, np.ndarray]:
    """Runs the hard thesis detector over a whole log (batch), in float64.

    The log is processed in chunks of ``CHUNK`` samples by one compiled kernel
    (ΔV̄ eq. 4.2.3, ΔP eq. 4.2.6, SPEC §10 filter continued from the previous
    chunk's state, eq. 4.2.4/4.2.9 flags), so memory per call stays small;
    results equal one ``thesis.detect(form="hard")`` call over the log. In
    ``"percentile"`` mode ε_v is numpy's linear percentile (SPEC §10).

    Args:
      log: dict with ``t`` (T,), ``foot_pos_b``, ``foot_vel_b``,
        ``foot_pos_des_b``, ``foot_vel_des_b`` (T, 4, 3) in B [m, m/s] and
        ``contact`` (T, 4) bool (see ``jaxslip.logs.read_log``).
      config: the detector config.
      eps_v_mode: ``"config"`` (the config's absolute ε_v) or ``"percentile"``
        (ε_v recomputed from this log: the config's percentile of each leg's
        filtered stance ΔV̄, thesis eq. 4.2.5; ∞ for a leg never in stance).
      source: name of the log, for error messages.

    Returns:
      dict of numpy arrays: ``slip`` (T, 4) bool, ``dv_bar``, ``dp`` (T, 4)
      float64 (filtered), ``contact`` (T, 4) bool, ``eps_v`` (4,).
    """
    if eps_v_mode not in EPS_V_MODES:
        raise InputError("--eps-v-mode", None, f"must be one of {EPS_V_MODES}")
    n = _check_log(log, source)
    t = np.asarray(log["t"], np.float64)
    contact = np.asarray(log["contact"], bool)
    feet = [np.asarray(log[k], np.float64) for k in FOOT_KEYS]
    size = min(CHUNK, 1 << (n - 1).bit_length())
    slip = np.empty((n, NUM_LEGS), bool)
    dv_bar = np.empty((n, NUM_LEGS))
    dp = np.empty((n, NUM_LEGS))
    with jax.enable_x64(True):
        params = config.to_params(np.float64)
        state = np.zeros((NUM_LEGS, 2))
        for start in range(0, n, size):
            stop = min(start + size, n)
            dt = np.diff(t[start:stop], prepend=t[start - 1] if start else t[0] - 1.0)
            chunk = [x[start:stop] for x in feet] + [contact[start:stop], dt]
            if stop - start < size:  # pad the last chunk; the filter is causal
                pad = size - (stop - start)
                chunk = [np.concatenate([c, np.repeat(c[-1:], pad, axis=0)]) for c in chunk]
            out = _chunk_jit(*chunk, state, start == 0, params)
            k = stop - start
            slip[start:stop], dv_bar[start:stop], dp[start:stop] = (
                np.asarray(o)[:k] for o in out[:3]
            )
            state = out[3]
    if eps_v_mode == "config":
        eps_v = np.asarray(config.eps_v, np.float64)
    else:  # eq. 4.2.5 offline: numpy's linear percentile of each leg's stance ΔV̄ (SPEC §10)
        eps_v = np.array(
            [
                np.percentile(dv_bar[contact[:, i], i], config.eps_v_percentile)
                if contact[:, i].any()
                else np.inf
                for i in range(NUM_LEGS)
            ]
        )
        slip = contact & (dv_bar > eps_v) & (dp > config.eps_p)
    return {"slip": slip, "dv_bar": dv_bar, "dp": dp, "contact": contact, "eps_v": eps_v}


class StreamingDetector:
    """The hard thesis detector one time step at a time (for a 1 kHz loop).

    Holds the low-pass filter state of ΔV̄ and ΔP for the 4 legs. Uses the
    config's absolute ε_v (a stream cannot see its own future percentile).
    Plain Python float64 arithmetic, identical in order to ``detect_log``.

    Example::

        det = StreamingDetector(load_config("tuned.json"))
        flags = det.step({"t": t, "foot_pos_b": p, "foot_vel_b": v,
                          "foot_pos_des_b": pd, "foot_vel_des_b": vd, "contact": c})
    """

    __slots__ = ("config", "_m", "_eps_v", "_eps_p", "_rc", "_t", "dv_bar", "dp")

    def __init__(self, config: Config):
        self.config = config
        self._m = float(config.margin_m)
        self._eps_v = tuple(float(e) for e in config.eps_v)
        self._eps_p = float(config.eps_p)
        cutoff = config.lowpass_cutoff_hz
        self._rc = None if cutoff is None else 1.0 / (2.0 * math.pi * float(cutoff))
        self.reset()

    def reset(self) -> None:
        """Forgets the filter state; the next sample starts a new stream (y_0 = x_0)."""
        self._t = None
        self.dv_bar = [0.0] * NUM_LEGS  # filtered ΔV̄ after the last step
        self.dp = [0.0] * NUM_LEGS  # filtered ΔP [m] after the last step

    def step(self, sample: Mapping[str, Any]) -> np.ndarray:
        """Processes one time step.

        Args:
          sample: mapping with ``t`` (float, s), ``foot_pos_b``, ``foot_vel_b``,
            ``foot_pos_des_b``, ``foot_vel_des_b`` ((4, 3) arrays or nested
            lists, B frame [m, m/s]) and ``contact`` ((4,) bool).

        Returns:
          (4,) bool slip flags β (LF, RF, LH, RH), a read-only array.
        """
        return _FLAG_PATTERNS[
            self.step_bits(
                sample["t"],
                sample["foot_pos_b"],
                sample["foot_vel_b"],
                sample["foot_pos_des_b"],
                sample["foot_vel_des_b"],
                sample["contact"],
            )
        ]

    def step_bits(self, t, foot_pos_b, foot_vel_b, foot_pos_des_b, foot_vel_des_b, contact) -> int:
        """Like ``step`` with positional arguments; returns the flags as bits (LF = bit 0).

        Each (4, 3) input becomes one flat list of Python floats (``ravel().tolist()``:
        one list per array, so few allocations and rare garbage collections), then
        eq. 4.2.3, 4.2.6, the SPEC §10 filter and eq. 4.2.4/4.2.9 run on floats, in
        the same order of operations as the batch kernel.
        """
        t = float(t)
        pos, vel, pos_d, vel_d = (
            _flat(foot_pos_b),
            _flat(foot_vel_b),
            _flat(foot_pos_des_b),
            _flat(foot_vel_des_b),
        )
        alpha = contact.tolist() if hasattr(contact, "tolist") else contact
        m, eps_v, eps_p, sqrt = self._m, self._eps_v, self._eps_p, math.sqrt
        dv_bar, dp = self.dv_bar, self.dp
        if self._t is None or self._rc is None:
            a = None  # y_0 = x_0, or no filter: y = x
        else:
            dt = t - self._t
            if not dt > 0.0:
                raise InputError("stream", "t", f"not increasing ({t} after {self._t})")
            a = dt / (self._rc + dt)  # SPEC §10
        self._t = t
        bits = 0
        for i in range(NUM_LEGS):
            j = 3 * i
            dx, dy, dz = vel_d[j], vel_d[j + 1], vel_d[j + 2]
            ex = (dx - vel[j]) / (abs(dx) + m)  # eq. 4.2.3
            ey = (dy - vel[j + 1]) / (abs(dy) + m)
            ez = (dz - vel[j + 2]) / (abs(dz) + m)
            dv = sqrt(ex * ex + ey * ey + ez * ez)
            qx, qy, qz, px, py, pz = (
                pos_d[j],
                pos_d[j + 1],
                pos_d[j + 2],
                pos[j],
                pos[j + 1],
                pos[j + 2],
            )
            p = abs(sqrt(qx * qx + qy * qy + qz * qz) - sqrt(px * px + py * py + pz * pz))  # 4.2.6
            if a is not None:
                y = dv_bar[i]
                dv = y + a * (dv - y)
                y = dp[i]
                p = y + a * (p - y)
            dv_bar[i] = dv
            dp[i] = p
            if alpha[i] and dv > eps_v[i] and p > eps_p:  # eq. 4.2.4, 4.2.9
                bits |= 1 << i
        return bits


def _flat(x) -> list:
    """A (4, 3) array or nested sequence as a flat list of 12 Python floats."""
    if hasattr(x, "ravel"):
        return x.ravel().tolist()
    return [float(c) for row in x for c in row]


def _flag_pattern(bits: int) -> np.ndarray:
    flags = np.array([bool(bits >> i & 1) for i in range(NUM_LEGS)])
    flags.setflags(write=False)
    return flags


_FLAG_PATTERNS = tuple(_flag_pattern(b) for b in range(1 << NUM_LEGS))
