"""Checks of a log's arrays: shapes, finite numbers, time stamps in seconds, plausibility.

Anything wrong raises ``InputError`` naming the file, the field and, where one
is at fault, the sample and column (``_sample``).
"""

import numpy as np

from jaxslip import schema
from jaxslip.errors import InputError
from jaxslip.estimate import _filter
from jaxslip.schema import FOOT_KEYS, JOINT_KEYS

#: Plausibility limits of a log's samples (README "Command line"). A value beyond one
#: is refused, naming the field, the first sample and the limit: it is a unit or scale
#: mistake or a broken sensor, not a robot walking, and would give flags without meaning.
#: IMU: ||specific force|| [m/s²] and ||angular rate|| [rad/s] (20 g, 50 rad/s).
#: One rule with the estimator's filter, which rejects such samples (``jaxslip.estimate``).
IMU_ACC_MAX_MPS2 = _filter.MAX_ACC_MPS2
IMU_GYRO_MAX_RADPS = _filter.MAX_GYRO_RADPS
#: Joints: positions within this margin of the robot's ranges [rad] (|q| <= 2π where the
#: robot's ranges are unknown: a config written before 2026-12-24), speeds up to
#: ``JOINT_SPEED_MAX_RADPS``, torques up to ``TORQUE_LIMIT_FACTOR`` × the motors' limits
#: (where unknown: × the torque of the whole robot's weight at a leg's length).
JOINT_MARGIN_RAD = 0.5
JOINT_SPEED_MAX_RADPS = 100.0
TORQUE_LIMIT_FACTOR = 3.0
#: Feet: positions within ``FOOT_REACH_FACTOR`` × the leg's length of B's origin,
#: speeds up to ``FOOT_SPEED_MAX_MPS``.
FOOT_REACH_FACTOR = 3.0
FOOT_SPEED_MAX_MPS = 50.0
#: Time stamps are seconds: the median step between 10 µs and 0.1 s (100 kHz to 10 Hz).
#: Integer stamps whose median step fits one unit's robot rates (50 Hz to 10 kHz) are
#: converted from it, with a note; other stamps are refused naming the unit they look like.
T_STEP_RANGE_S = (1e-5, 0.1)
INTEGER_STAMP_UNITS = (("ns", 1e-9), ("µs", 1e-6), ("ms", 1e-3))
_ROBOT_RATE_STEP_S = (1e-4, 0.02)


def _fail(source, field, problem):
    raise InputError(source, field, problem)


def _seconds(raw_t: np.ndarray, source: str, notes: list) -> np.ndarray:
    """The log's time stamps in seconds (integer ns / µs / ms stamps converted, with a note).

    Raises:
      InputError: stamps that are not seconds and no unit explains (naming the unit they
        look like).
    """
    if raw_t.dtype.kind in "mM":  # numpy timedelta64 / datetime64: their own unit
        ns = (raw_t - raw_t[0]).astype("timedelta64[ns]").astype(np.int64)
        notes.append(f"t: {raw_t.dtype} time stamps converted to seconds from the first")
        return ns * 1e-9
    if np.issubdtype(raw_t.dtype, np.integer):
        t_int = raw_t.astype(np.int64)
        step = float(np.median(np.diff(t_int)))
        for unit, scale in INTEGER_STAMP_UNITS:
            if _ROBOT_RATE_STEP_S[0] <= step * scale <= _ROBOT_RATE_STEP_S[1]:
                notes.append(f"t: integer time stamps read as {unit} (median step {step:g} {unit}"
                             f", {1 / (step * scale):g} Hz) and converted to seconds")  # fmt: skip
                return (t_int - t_int[0]) * scale + t_int[0] * scale
        _fail(
            source,
            "t",
            f"integer time stamps with a median step of {step:g}: neither "
            "seconds nor ns, µs or ms at a robot's rate (50 Hz to 10 kHz); give seconds",
        )
    t = raw_t.astype(np.float64)
    steps = np.diff(t)
    if steps.size and np.all(np.isfinite(steps)) and np.all(steps > 0):
        step = float(np.median(steps))
        lo, hi = T_STEP_RANGE_S
        if not lo <= step <= hi:
            looks = next((f"; it looks like {u} (divide by {1 / sc:g})" for u, sc in
                          INTEGER_STAMP_UNITS if lo <= step * sc <= hi), "")  # fmt: skip
            _fail(source, "t", f"median time step {step:g} s ({1 / step:g} Hz) is outside "
                  f"{lo:g} to {hi:g} s: time stamps must be seconds{looks}")  # fmt: skip
    return t


def _check_range(source, key, values, limit, unit, what, t) -> None:
    """Refuses the first sample of ``values`` (T, ...) beyond ``limit`` (broadcast to it)."""
    bad = ~(np.abs(values) <= limit)
    if np.any(bad):
        index = np.argwhere(bad)[0]
        k = int(index[0])
        at = tuple(int(i) for i in index[1:])
        value = float(np.abs(values[tuple(index)]))
        lim = float(np.broadcast_to(limit, values.shape)[tuple(index)])
        where = ""
        if at and values.shape[1:] == (schema.NUM_JOINTS,):
            where = f", column {schema.csv_columns(key)[at[0]]}"
        elif at and values.shape[1:] == (len(schema.LEGS),):
            where = f", leg {schema.LEGS[at[0]]}"
        _fail(
            source,
            key,
            f"sample {k} (t = {t[k]:g} s{where}): {what} {value:g} {unit} is "
            f"beyond the plausible {lim:g} {unit}; check the log's units and scale",
        )


def check_plausible(out: dict, source: str, robot) -> None:
    """Refuses samples no robot walking gives (the limits above; README "Command line").

    Args:
      out: the log's validated arrays (``t`` in seconds).
      source: the file name, for error messages.
      robot: the ``Robot`` whose joint ranges, torque limits, weight and leg length set
        the joints' and feet's limits, or None (robot-independent bounds).

    Raises:
      InputError: naming ``source``, the field, the first bad sample and the limit.
    """
    t = out["t"]
    for key, limit, unit in (("imu_acc_b", IMU_ACC_MAX_MPS2, "m/s²"),
                             ("imu_gyro_b", IMU_GYRO_MAX_RADPS, "rad/s")):  # fmt: skip
        if key in out:
            _check_range(source, key, np.linalg.norm(out[key], axis=-1), limit, unit, "norm", t)
    lower = getattr(robot, "joint_lower", np.full(schema.NUM_JOINTS, np.nan))
    upper = getattr(robot, "joint_upper", np.full(schema.NUM_JOINTS, np.nan))
    known = np.isfinite(lower) & np.isfinite(upper)
    centre = np.where(known, 0.5 * (lower + upper), 0.0)
    half = np.where(known, 0.5 * (upper - lower) + JOINT_MARGIN_RAD, 2 * np.pi)
    torque = getattr(robot, "torque_limit_nm", np.full(schema.NUM_JOINTS, np.nan))
    weight_nm = 9.80665 * getattr(robot, "mass_kg", 100.0) * getattr(robot, "leg_length_m", 1.0)
    torque_max = TORQUE_LIMIT_FACTOR * np.where(np.isfinite(torque), torque, weight_nm)
    for key in JOINT_KEYS:
        if key in out and key in ("q", "q_des"):
            _check_range(source, key, out[key] - centre, half, "rad", "distance from the "
                         "joint range's centre", t)  # fmt: skip
        elif key in out:
            _check_range(source, key, out[key], JOINT_SPEED_MAX_RADPS, "rad/s", "speed", t)
    if "tau" in out:
        _check_range(source, "tau", out["tau"], torque_max, "Nm", "torque", t)
    reach = FOOT_REACH_FACTOR * getattr(robot, "leg_length_m", 1.0)
    for key in FOOT_KEYS:
        if key in out:
            norm = np.linalg.norm(out[key], axis=-1)
            if key.startswith("foot_pos"):
                _check_range(source, key, norm, reach, "m", "distance from B's origin", t)
            else:
                _check_range(source, key, norm, FOOT_SPEED_MAX_MPS, "m/s", "speed", t)


def _array(raw, key, shape, source, dtype=np.float64) -> np.ndarray:
    value = raw[key]
    try:
        arr = np.asarray(value)
    except Exception:  # noqa: BLE001 - anything numpy cannot make an array of
        _fail(source, key, "not a numeric array")
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.bool_)
    ):
        _fail(source, key, f"must be numeric, got dtype {arr.dtype}")
    if arr.shape != shape:
        _fail(source, key, f"must have shape {shape}, got {arr.shape}")
    if np.iscomplexobj(arr):
        _fail(source, key, f"must be real numbers, got dtype {arr.dtype}")
    arr = arr.astype(dtype)
    if dtype == np.float64 and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        _fail(source, key, f"NaN or inf at {_sample(key, bad)}")
    return arr


def _sample(key: str, index) -> str:
    """``index`` of an array ``key`` in a user's words: ``sample 9, column q_LF_KFE``."""
    index = tuple(int(i) for i in index)
    if not index:
        return "the value"
    where = f"sample {index[0]}"
    if len(index) > 1:
        try:
            cols = schema.csv_columns(key)
            where += f", column {cols[int(np.ravel_multi_index(index[1:], schema.shape(key)))]}"
        except (KeyError, ValueError, IndexError):
            where += f", index {list(index[1:])}"
    return where


def _directions(arr: np.ndarray, source: str, key: str) -> np.ndarray:
    """Unit vectors of the rows of ``arr`` (rows whose norm overflows are scaled first)."""
    norm = np.linalg.norm(arr, axis=-1, keepdims=True)
    if not np.all(np.any(arr != 0, axis=-1)):
        _fail(source, key, "must be non-zero vectors")
    if np.all(np.isfinite(norm) & (norm > 0)):
        return arr / norm  # the C++ driver's arithmetic (parity to the bit)
    scale = np.max(np.abs(arr), axis=-1, keepdims=True)
    scaled = arr / scale
    return scaled / np.linalg.norm(scaled, axis=-1, keepdims=True)


def _bool_array(raw, key, n, source) -> np.ndarray:
    arr = _array(raw, key, (n, 4), source)
    if not np.all((arr == 0) | (arr == 1)):
        _fail(source, key, "must be boolean (0 or 1)")
    return arr.astype(bool)
