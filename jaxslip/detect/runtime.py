"""The hard-threshold runtime for any registered detector: config, batch, streaming.

* ``load_config`` / ``validate_config`` / ``save_config``: the SPEC §12 JSON
  config (schema 2: ``detector``, its ``params``, ``contact_f_min``,
  ``provenance`` and, since SPEC §13, ``robot``: the robot's name, digest,
  joint names and kinematic chain, so that joint-level logs are turned into
  foot level and contact is estimated from torques without MuJoCo). A
  schema-1 file (SPEC §10) still loads, as the thesis detector. Every field
  is checked (presence, type, range, 4 values per leg); unknown fields,
  detectors and schema versions are rejected. Problems raise
  ``InputError`` naming the file and field. Configs are written as schema 2.
* ``detect_log``: the hard detector over a whole log in float64, as jit-
  compiled kernels run over chunks of ``CHUNK`` samples with the detector's
  carry passed across (same signals and flags as one call over the log; per-
  sample cost does not grow with the log's length).
* ``StreamingDetector``: the same detector one sample at a time (the
  detector's plain-Python stepper), for a 1 kHz control loop; it gives the
  flags of ``detect_log`` with the config's parameters. Float64 on both
  sides on purpose: in float32 the two paths would differ by ~1e-7 relative,
  so flags near a threshold could differ, and long logs' time stamps need
  float64 for dt anyway.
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

from jaxslip import configs, files, schema
from jaxslip.detect import core, registry, thesis
from jaxslip.errors import InputError
from jaxslip.robots import robot as robot_mod
from jaxslip.schema import NUM_LEGS

SCHEMA_VERSION = 2
SCHEMA_VERSIONS = (1, 2)
CALIBRATIONS = ("config", "log")
_FIELDS = ("schema_version", "detector", "params", "contact_f_min", "contact", "provenance",
           "robot")  # fmt: skip
_FIELDS_V1 = ("schema_version", *(p.name for p in thesis.FIELDS), "contact_f_min", "provenance")
_FLOAT_MAX = float(np.finfo(np.float64).max)


@dataclass(frozen=True)
class Config:
    """A validated detector config (SPEC §12, schema version 2).

    Attributes:
      detector: the registered detector's name.
      params: that detector's parameter pytree (float64 numpy values).
      contact_f_min: GRF threshold [N] when contact is estimated from torques, > 0.
      provenance: free-form record (data, seed, metrics, versions).
      robot: the robot it was tuned for (a runtime ``jaxslip.robots.Robot``: name,
        digest, joint names, chain); None for a config written before robots
        were recorded (then the caller chooses the robot).
      contact: the dynamic contact estimate's ``model.contact.ContactParams``
        (SPEC §3: full leg dynamics, foot height, hysteresis), or None: the
        quasi-static ||F|| > ``contact_f_min`` of configs before 2026-12-23.
    """

    detector: str
    params: Any
    contact_f_min: float
    provenance: dict = field(default_factory=dict)
    robot: Any = None
    contact: Any = None

    @property
    def contact_model(self):
        """What the contact estimate takes: the ``ContactParams``, or F_min [N] (quasi-static)."""
        return self.contact if self.contact is not None else self.contact_f_min

    @property
    def det(self) -> core.Detector:
        """The ``core.Detector`` this config is for."""
        return registry.get(self.detector)

    def to_json(self) -> dict[str, Any]:
        """The config as the SPEC §12 JSON object (schema version 2)."""
        obj = {
            "schema_version": SCHEMA_VERSION,
            "detector": self.detector,
            "params": core.as_floats(self.det, self.params),
            "contact_f_min": self.contact_f_min,
            "provenance": self.provenance,
        }
        if self.contact is not None:
            obj["contact"] = contact_to_json(self.contact)
        if self.robot is not None:
            obj["robot"] = self.robot.to_config()
        return obj


def contact_to_json(params) -> dict[str, float]:
    """A ``ContactParams`` as the config's ``contact`` object."""
    return {k: float(v) for k, v in params._asdict().items()}


def _contact_from_json(obj: Any, source: str, robot):
    """The config's ``contact`` object as ``ContactParams`` (every field checked)."""
    from jaxslip.model.contact import CONTACT_FIELDS, ContactParams

    if not isinstance(obj, dict):
        raise InputError(source, "contact", "must be a JSON object")
    for key in obj:
        if key not in CONTACT_FIELDS:
            raise InputError(source, f"contact.{key}", "unknown field")
    values = {}
    for key in CONTACT_FIELDS:
        if key not in obj:
            raise InputError(source, f"contact.{key}", "missing")
        low = 1.0 if key == "planned_gain" else 0.0
        p = core.Param(key, "", 1.0, low=low, low_open=key != "planned_gain")
        values[key] = core._number(obj[key], source, f"contact.{key}", p)
    if values["f_off_n"] > values["f_on_n"]:
        raise InputError(source, "contact.f_off_n", f"must be <= contact.f_on_n "
                         f"({values['f_on_n']:g}), got {values['f_off_n']:g}")  # fmt: skip
    if robot is None or not np.all(np.isfinite(robot.joint_damping)):
        raise InputError(
            source, "robot.joints",
            "missing: the dynamic contact estimate (contact) needs the robot's joint terms",
        )  # fmt: skip
    return ContactParams(**values)


def make_config(
    det: core.Detector,
    params,
    contact_f_min: float,
    provenance: dict | None = None,
    robot=None,
) -> Config:
    """A validated ``Config`` of ``det`` with ``params`` (arrays or floats), for ``robot``.

    Raises:
      InputError: a value the runtime would not accept (e.g. a calibrated
        threshold that is not finite because a leg never touched the ground).
    """
    from jaxslip.model.contact import ContactParams

    contact = contact_f_min if isinstance(contact_f_min, ContactParams) else None
    obj = {
        "schema_version": SCHEMA_VERSION,
        "detector": det.name,
        "params": core.as_floats(det, params),
        "contact_f_min": float(contact.f_on_n if contact is not None else contact_f_min),
        "provenance": provenance or {},
    }
    if contact is not None:
        obj["contact"] = contact_to_json(contact)
    if robot is not None:
        obj["robot"] = robot.to_config()
    return validate_config(obj, f"{det.name} config")


def _check_fields(obj: dict, allowed, source: str) -> None:
    for key in obj:
        if key not in allowed:
            raise InputError(source, key, "unknown field")


def _check_numbers(obj: Any, source: str) -> None:
    """Refuses a NaN, an infinity or an integer beyond float64 anywhere in a config.

    Python's ``json`` reads ``NaN``, ``Infinity`` and ``1e999`` (as inf), which standard
    JSON has not (``save_config`` could not write them back), and integers of any size,
    which ``float`` cannot convert beyond ~1.8e308 (OverflowError).

    Raises:
      InputError: naming ``source`` and the field (``params.threshold_mps[0]``).
    """
    todo = [(None, obj)]  # iterative: a deeply nested config must not overflow the stack
    while todo:
        where, value = todo.pop()
        if isinstance(value, dict):  # reversed: the first bad value in the file is named
            todo.extend(reversed([(f"{where}.{k}" if where else str(k), v)
                                  for k, v in value.items()]))  # fmt: skip
        elif isinstance(value, list | tuple):
            todo.extend(reversed([(f"{where}[{i}]", v) for i, v in enumerate(value)]))
        elif isinstance(value, float | np.floating) and not math.isfinite(value):
            raise InputError(source, where, f"must be finite, got {float(value):g}")
        elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > _FLOAT_MAX:
            raise InputError(
                source,
                where,
                "must be a number within float64's range (about "
                f"1.8e308), got one of {len(format(value, 'x')) * 1.204:.0f} digits",
            )


def _common(obj: dict, source: str) -> tuple[float, dict]:
    p = core.Param("contact_f_min", "", 50.0, low=0.0)
    if "contact_f_min" not in obj:
        raise InputError(source, "contact_f_min", "missing")
    f_min = core._number(obj["contact_f_min"], source, "contact_f_min", p)
    if "provenance" not in obj:
        raise InputError(source, "provenance", "missing")
    if not isinstance(obj["provenance"], dict):
        raise InputError(source, "provenance", "must be a JSON object")
    return f_min, dict(obj["provenance"])


def validate_config(obj: Any, source: str = "config") -> Config:
    """Validates a parsed config object (schema 2, or schema 1 as the thesis detector).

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
    _check_numbers(obj, source)
    if "schema_version" not in obj:
        raise InputError(source, "schema_version", "missing")
    version = obj["schema_version"]
    if isinstance(version, bool) or not isinstance(version, int) or version not in SCHEMA_VERSIONS:
        raise InputError(
            source, "schema_version", f"unknown version {version!r} (this jaxslip reads 1 and 2)"
        )
    if version == 1:  # SPEC §10: the thesis detector's fields at top level
        _check_fields(obj, _FIELDS_V1, source)
        names = [p.name for p in thesis.FIELDS]
        params = core.params_from_json(
            thesis.DETECTOR, {k: obj[k] for k in names if k in obj}, source, prefix=None
        )
        return Config("thesis", params, *_common(obj, source))
    _check_fields(obj, _FIELDS, source)
    if "detector" not in obj:
        raise InputError(source, "detector", "missing")
    det = registry.get(obj["detector"], source, "detector")
    if "params" not in obj:
        raise InputError(source, "params", "missing")
    params = core.params_from_json(det, obj["params"], source)
    robot = robot_mod.from_config(obj["robot"], source) if "robot" in obj else None
    contact = _contact_from_json(obj["contact"], source, robot) if "contact" in obj else None
    return Config(det.name, params, *_common(obj, source), robot, contact)


def load_config(path: str | os.PathLike) -> Config:
    """Reads and validates a config file (SPEC §12; schema 1 files load as thesis).

    Args:
      path: a config file, or the name of a shipped config (``jaxslip.configs``:
        ``jaxslip.configs.shipped()``; an existing file of that name wins).

    Raises:
      InputError: neither a file nor a shipped config (naming the shipped ones),
        unreadable file, invalid JSON, or an invalid field.
    """
    path = configs.resolve(path)
    try:
        with open(path, encoding="utf-8") as f:
            obj = json.load(f)
    except OSError as err:
        raise InputError(str(path), None, f"cannot read config: {err.strerror or err}") from None
    except ValueError as err:  # JSONDecodeError, UnicodeDecodeError, an int of > 4300 digits
        raise InputError(str(path), None, f"not valid JSON: {err}") from None
    except RecursionError:
        raise InputError(str(path), None, "not valid JSON: nested too deeply") from None
    return validate_config(obj, str(path))


def save_config(config: Config, path: str | os.PathLike) -> None:
    """Validates ``config`` and writes it as schema-2 JSON, atomically."""
    obj = config.to_json()
    validate_config(obj, os.fspath(path))
    text = json.dumps(obj, indent=2, allow_nan=False) + "\n"
    files.atomic_write_bytes(path, lambda f: f.write(text.encode("utf-8")))


# detect_log runs the log in chunks of at most CHUNK samples (a power of two:
# short logs are padded up to the next power of two, so few shapes compile).
# Per-chunk buffers stay small and are reused between calls; one XLA call over
# a whole 10-minute log allocated ~150 MB of fresh temporaries per call, and
# their first-touch page faults made long logs ~2× slower per sample.
CHUNK = 8192


@jax.jit(static_argnums=0)
def _signals_chunk(det: core.Detector, log, params, carry):
    return det.signals(log, params, carry)


@jax.jit(static_argnums=0)
def _flags_chunk(det: core.Detector, signals, params, carry):
    return det.flags(signals, params, None, carry)


@jax.jit(static_argnums=0)
def _detect_chunk(det: core.Detector, log, params, carry):
    """Signals and flags of one chunk in one call (config calibration: one pass)."""
    sig_carry, flag_carry = (None, None) if carry is None else carry
    sig, sig_carry = det.signals(log, params, sig_carry)
    flags, flag_carry = det.flags(sig, params, None, flag_carry)
    return sig, flags, (sig_carry, flag_carry)


@jax.jit(static_argnums=0)
def _calibrate(det: core.Detector, signals, params):
    return det.calibrate(signals, params)


def check_robot(
    config: Config,
    log: Mapping[str, Any],
    source: str,
    allow: bool = False,
    robot=None,
    notes: list | None = None,
) -> None:
    """Refuses a log recorded on another robot than the one it is read with (SPEC §13).

    The robot is the config's, else ``robot`` (the CLI's ``--robot`` for a config
    that records none), else ``robots.DEFAULT``'s (HyQ, as configs before robots
    were recorded). A log names its robot in ``robot`` (NPZ logs written by
    jaxslip do); ROS bags are matched by their joint names when read
    (``jaxslip.logs.joint_order``). A log that names none gets a note naming the
    robot assumed.

    Raises:
      InputError: the names differ and ``allow`` is False; or the config records
        no robot, none was given, and the log names a robot other than the default.
    """
    notes = [] if notes is None else notes
    used = config.robot if config.robot is not None else robot
    used_name = used.name if used is not None else _default_robot_name()
    if "robot" not in log:
        whose = (
            "the config's"
            if config.robot is not None
            else ("given by --robot" if robot is not None else "the default; --robot names another")
        )
        notes.append(f"the log names no robot; read as {used_name}'s ({whose})")
        return
    name = str(np.asarray(log["robot"]))
    if allow or name == used_name:
        return
    if used is None:
        raise InputError(source, "robot", f"the log is of robot {name!r} and the config records "
                         f"no robot: give the log's robot (--robot {name}, a shipped name or "
                         "its spec file), or --allow-robot-mismatch to read it as "
                         f"{used_name}'s")  # fmt: skip
    tuned = "the config is tuned for" if config.robot is not None else "--robot names"
    raise InputError(source, "robot", f"the log is of robot {name!r}, {tuned} {used_name!r} "
                     "(--allow-robot-mismatch runs it anyway)")  # fmt: skip


def _default_robot_name() -> str:
    from jaxslip import robots

    return robots.DEFAULT


def check_dataset_robot(config: Config, robot, source: str, allow: bool = False) -> None:
    """Refuses a dataset of another robot than the config's (name and digest, SPEC §13).

    Raises:
      InputError: they differ and ``allow`` is False.
    """
    if allow or config.robot is None or config.robot == robot:
        return
    raise InputError(
        source,
        "robot",
        f"the dataset is of robot {robot.name!r} (digest "
        f"{robot.digest}), the config is tuned for {config.robot.name!r} (digest "
        f"{config.robot.digest}); --allow-robot-mismatch runs it anyway",
    )


def check_log(det: core.Detector, log: Mapping[str, Any], source: str) -> int:
    """Checks that ``log`` has what ``det`` reads, with consistent shapes; returns T.

    Raises:
      InputError: a missing key (naming the detector that needs it), a bad shape
        or non-increasing ``t``.
    """
    core.check_inputs(det, log, source)
    t = np.asarray(log["t"])
    if t.ndim != 1 or t.shape[0] < 2:
        raise InputError(source, "t", f"must be (T,) with T >= 2, got shape {t.shape}")
    n = t.shape[0]
    if not np.all(np.diff(t) > 0):
        raise InputError(source, "t", "must be strictly increasing")
    for key in core.input_keys(det, log)[1:]:
        shape = np.shape(log[key])
        if shape[:1] != (n,):
            raise InputError(source, key, f"must have {n} samples (shape ({n}, ...)), got {shape}")
    for key in ("contact", *(k for k in det.optional_inputs if k in log)):
        want = (n, *schema.shape(key))
        if np.shape(log[key]) != want:
            raise InputError(source, key, f"must have shape {want}")
    return n


def _chunks(n: int):
    size = min(CHUNK, 1 << (n - 1).bit_length())
    for start in range(0, n, size):
        yield start, min(start + size, n), size


def _padded(tree, start, stop, size):
    """Rows [start, stop) of every leaf, padded to ``size`` rows by repeating the last."""

    def cut(x):
        c = x[start:stop]
        if stop - start < size:  # pad the last chunk; every detector is causal
            c = np.concatenate([c, np.repeat(c[-1:], size - (stop - start), axis=0)])
        return c

    return jax.tree.map(cut, tree)


def detect_log(
    log: Mapping[str, np.ndarray],
    config: Config,
    calibration: str = "config",
    source: str = "log",
) -> dict[str, np.ndarray]:
    """Runs the config's hard detector over a whole log (batch), in float64.

    The log is processed in chunks of ``CHUNK`` samples by compiled kernels
    (the detector's ``signals`` continued from the previous chunk's carry,
    then its ``flags``), so memory per call stays small; the results equal one
    call over the whole log.

    Args:
      log: dict with ``t`` (T,), ``contact`` (T, 4) bool and the detector's
        inputs (see ``jaxslip.logs.read_log``), and its optional inputs where
        the log has them (the estimator's ``contact_force_ratio``, which
        ``read_log`` adds where it estimates contact from the torques).
      config: the detector config.
      calibration: ``"config"`` (the config's parameters as they are) or
        ``"log"`` (the detector's calibrated fields recomputed from this log,
        e.g. the thesis's ε_v as the config's percentile of each leg's
        filtered stance ΔV̄, eq. 4.2.5 offline).
      source: name of the log, for error messages.

    Returns:
      dict of numpy arrays: ``slip`` (T, 4) bool, ``contact`` (T, 4) bool, the
      detector's ``outputs`` (e.g. ``dv_bar``, ``dp``) and its calibrated
      parameters (e.g. ``eps_v`` (4,)).

    Raises:
      InputError: a missing input or bad shape, or ``"log"`` calibration of a
        detector that has nothing to calibrate.
    """
    det = config.det
    if calibration not in CALIBRATIONS:
        raise InputError(source, "calibration", f"must be one of {CALIBRATIONS}")
    calibrated = [p.name for p in det.fields if p.calibrated]
    if calibration == "log" and not calibrated:
        raise InputError(
            source, "calibration", f"detector {det.name!r} has no calibrated parameters"
        )
    n = check_log(det, log, source)
    arrays = {
        k: np.asarray(log[k], bool if k == "contact" else np.float64)
        for k in core.input_keys(det, log)
    }
    with jax.enable_x64(True):
        params = core.astype(config.params, jnp.float64)
        sig, carry = None, None
        slip = np.empty((n, NUM_LEGS), bool)
        for start, stop, size in _chunks(n):
            chunk = _padded(arrays, start, stop, size)
            if calibration == "config":  # one pass: signals and flags of each chunk
                part, flags, carry = _detect_chunk(det, chunk, params, carry)
                slip[start:stop] = np.asarray(flags)[: stop - start]
            else:
                part, carry = _signals_chunk(det, chunk, params, carry)
            if sig is None:  # preallocated outputs, written chunk by chunk
                sig = jax.tree.map(lambda x: np.empty((n,) + x.shape[1:], x.dtype), part)
            rows = slice(start, stop)
            for out, x in zip(jax.tree.leaves(sig), jax.tree.leaves(jax.device_get(part)),
                              strict=True):  # fmt: skip
                out[rows] = x[: stop - start]
        if calibration == "log":  # calibrated from the whole log, then a second pass
            params = _calibrate(det, jax.tree.map(lambda x: x[None], sig), params)
            carry = None
            for start, stop, size in _chunks(n):
                flags, carry = _flags_chunk(det, _padded(sig, start, stop, size), params, carry)
                slip[start:stop] = np.asarray(flags)[: stop - start]
        params = jax.device_get(params)
    out = {"slip": slip, "contact": arrays["contact"]}
    out.update({k: np.asarray(v) for k, v in det.outputs(sig).items()})
    out.update({k: np.asarray(getattr(params, k), np.float64) for k in calibrated})
    return out


class StreamingDetector:
    """A config's hard detector one time step at a time (for a 1 kHz loop).

    Wraps the detector's plain-Python stepper (``core.Detector.stream``); uses
    the config's parameters as they are (a stream cannot see its own future,
    so calibrated thresholds come from the config). Gives the flags of
    ``detect_log(..., calibration="config")`` on the same data.

    Example::

        det = StreamingDetector(load_config("tuned.json"))
        flags = det.step({"t": t, "contact": c, "foot_pos_b": p, ...})  # the detector's inputs

    A sample without ``contact`` but with ``q``, ``qd``, ``tau`` (and
    ``gravity_b``, ``stance_planned`` where the robot has them) gets it from
    the config's dynamic contact estimate (``model.contact.StreamingContact``,
    the batch estimate's program), with the flag gate's ``contact_force_ratio``.
    """

    __slots__ = ("config", "stepper", "_step", "contact")

    def __init__(self, config: Config):
        self.config = config
        self.stepper = config.det.stream(config.params)
        self._step = self.stepper.step
        self.contact = None
        if config.contact is not None:
            from jaxslip.model.contact import StreamingContact

            self.contact = StreamingContact(config.robot, config.contact)

    def reset(self) -> None:
        """Forgets the detector's state; the next sample starts a new stream."""
        self.stepper.reset()
        if self.contact is not None:
            self.contact.reset()

    def step(self, sample: Mapping[str, Any]) -> np.ndarray:
        """Processes one time step.

        Args:
          sample: mapping with ``t`` (float, s), ``contact`` ((4,) bool) and the
            detector's inputs at this instant ((4, 3) arrays or nested lists,
            (3,) / (4,) vectors; SPEC §10/§11 names and frames), and its
            optional inputs where the batch path would have them.

        Returns:
          (4,) bool slip flags β (LF, RF, LH, RH), a read-only array.
        """
        if "contact" not in sample and self.contact is not None:
            contact, ratio = self.contact.step(sample)
            sample = {**sample, "contact": contact, "contact_force_ratio": ratio}
        return _FLAG_PATTERNS[self._step(sample)]

    def __getattr__(self, name):
        # the stepper's own state (e.g. the thesis's filtered dv_bar, dp)
        return getattr(object.__getattribute__(self, "stepper"), name)


def _flag_pattern(bits: int) -> np.ndarray:
    flags = np.array([bool(bits >> i & 1) for i in range(NUM_LEGS)])
    flags.setflags(write=False)
    return flags


_FLAG_PATTERNS = tuple(_flag_pattern(b) for b in range(1 << NUM_LEGS))

__all__ = [
    "CHUNK",
    "Config",
    "StreamingDetector",
    "check_dataset_robot",
    "check_log",
    "check_robot",
    "detect_log",
    "load_config",
    "make_config",
    "save_config",
    "validate_config",
]
