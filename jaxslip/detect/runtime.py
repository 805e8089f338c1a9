"""The hard-threshold runtime for any registered detector: batch and streaming.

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
* ``check_log``, ``check_robot``, ``check_dataset_robot``: what a log or a dataset
  must match before a config runs on it.

The config (SPEC §12: ``Config``, ``load_config``, ``validate_config``,
``save_config``, ``make_config``) lives in ``jaxslip.detect.config``; those names are
re-imported here for the code that still reaches them through this module.
"""

from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip import schema
from jaxslip.detect import core
from jaxslip.detect.config import (  # noqa: F401 (re-imported: their old home)
    Config,
    load_config,
    make_config,
    save_config,
    validate_config,
)
from jaxslip.errors import InputError
from jaxslip.schema import NUM_LEGS

CALIBRATIONS = ("config", "log")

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
    "CALIBRATIONS",
    "CHUNK",
    "StreamingDetector",
    "check_dataset_robot",
    "check_log",
    "check_robot",
    "detect_log",
]
