"""Robot-log readers: NPZ, CSV and ROS1/ROS2 bags -> one dict of named arrays.

A reader delivers what the file has, validated, under the SPEC §10/§11 names
(``jaxslip.schema``); which of them a detector needs is the detector's
business (``Detector.inputs``: only a missing *needed* key is an error, and it
names the key and the detector, ``jaxslip.detect.core.check_inputs``):

* ``t`` (T,) float64 [s], finite, strictly increasing, T >= 2 (always);
* joint level ``q``, ``qd`` (measured), ``q_des``, ``qd_des`` (desired), ``tau``
  (T, 12) float64 [rad, rad/s, Nm], legs LF, RF, LH, RH × HAA, HFE, KFE;
* foot level ``foot_pos_b``, ``foot_vel_b`` (measured), ``foot_pos_des_b``,
  ``foot_vel_des_b`` (desired) (T, 4, 3) float64, B frame [m, m/s] — read
  directly or, where absent, computed from the joint-level arrays through the
  robot's kinematic chain (``jaxslip.model.kinematics``; ``robot``); desired
  states are needed only by the thesis and Focchi one-leg rules;
* ``contact`` (T, 4) bool — read, or, when absent and ``q``, ``qd``, ``tau``
  are there, estimated from the torques (SPEC §3, ``jaxslip.model.contact``)
  with ``gravity_b`` (default level ground) by the given contact model: the
  dynamic estimate (``ContactParams``: leg dynamics with q̈, foot height,
  hysteresis; told ``stance_planned`` (T, 4) where the log has it), which adds
  ``contact_normal_n`` (T, 4) [N] and ``contact_force_ratio`` (the flag gate's
  ``contact.gate_ratio``), or the quasi-static ||F|| > F_min of configs before
  2026-12-23, which adds ``grf_b`` (T, 4, 3) [N] and ``contact_force_ratio`` =
  ||F|| / F_min (the estimator's flag gate reads it);
* IMU (SPEC §11): ``imu_gyro_b`` (T, 3) [rad/s], ``imu_acc_b`` (T, 3)
  specific force [m/s²], ``gravity_b`` (T, 3) unit gravity direction in B,
  ``base_quat_w`` (T, 4) attitude (w, x, y, z). Where ``gravity_b`` is absent
  it comes from ``base_quat_w`` (Rᵀ (0, 0, −1)), or else, with gyro and
  accelerometer, from an attitude filter (``jaxslip.estimate.attitude``), or
  else from the accelerometer alone (``gravity_from_accelerometer``: the
  low-passed specific force, good while the trunk does not accelerate for
  long); a note says which.

An NPZ log may also hold ``robot`` (a string): the name of the robot it was
recorded on, checked against the config's (``jaxslip.detect.runtime``).
Anything wrong — unreadable file, missing column of a key, wrong shape,
NaN/inf, time not strictly increasing — raises ``InputError`` naming the file
and the field.

CSV format: one header row of column names, then one row per sample, comma
separated, numbers only. Column names (``jaxslip.schema.csv_columns``; LEG in
LF RF LH RH, AXIS in x y z, JOINT in HAA HFE KFE, the joint roles whatever
the robot calls them): ``t``; ``foot_pos_b_LEG_AXIS`` ... (e.g.
``foot_vel_des_b_RH_z``); ``q_LEG_JOINT``, ``qd_LEG_JOINT``, ``q_des_LEG_JOINT``,
``qd_des_LEG_JOINT``, ``tau_LEG_JOINT`` (e.g. ``q_LF_HAA``); ``contact_LEG`` (0
or 1); ``gravity_b_AXIS``, ``imu_gyro_b_AXIS``, ``imu_acc_b_AXIS``;
``base_quat_w_w`` ... ``base_quat_w_z``. Each array is all of its columns or
none.

ROS bags (ROS1 ``.bag`` files, ROS2 bag folders; read with ``rosbags``): a
``sensor_msgs/JointState`` topic of the measured joints (position → q,
velocity → qd, effort → tau), optionally one of the desired joints (position →
q_des, velocity → qd_des), and optionally a ``sensor_msgs/Imu`` topic
(angular_velocity → imu_gyro_b, linear_acceleration → imu_acc_b, the specific
force in the IMU frame, taken as B; orientation → base_quat_w and gravity_b =
Rᵀ (0, 0, −1) when the orientation is set, else gravity from the attitude filter on
gyro and accelerometer), each held at the measured joint-state stamps (zero-order
hold; measured samples before the first desired or IMU sample are dropped).
Topic names are configurable (``RosTopics``). Joints are matched by name
through the robot's map (``robot.joint_names``: ``lf_haa_joint`` for HyQ,
``FR_hip_joint`` for a Unitree robot, with or without ``_joint``,
case-insensitive; jaxslip's ``LF_HAA`` also matches); a bag whose joints are
not the robot's is refused naming the missing joint. Time is the header stamp
(the bag's receive time when the stamp is zero).
"""

import functools
import os
import zipfile
import zlib
from pathlib import Path
from typing import NamedTuple

import numpy as np

from jaxslip import rotations, schema
from jaxslip.errors import InputError
from jaxslip.estimate import _filter
from jaxslip.schema import (
    FOOT_FROM_JOINTS,
    FOOT_KEYS,
    IMU_KEYS,
    JOINT_KEYS,
    ORIENTATION_KEY,
)

#: Time constant of the accelerometer low-pass that estimates gravity [s].
GRAVITY_FROM_ACC_S = 1.0
#: Keys a log may carry besides ``t`` (``jaxslip.schema.LOG_KEYS``).
LOG_KEYS = tuple(schema.LOG_KEYS)
CSV_KEYS = tuple(schema.LOG_KEYS)
_CSV_NAMES = frozenset(c for key in ("t", *CSV_KEYS) for c in schema.csv_columns(key))


class RosTopics(NamedTuple):
    """Topic names of a ROS bag log.

    ``joint_states`` is ``sensor_msgs/JointState`` (required); ``joint_states_des``
    the desired joint states (optional: only the thesis and Focchi one-leg rules
    read them); ``imu`` is ``sensor_msgs/Imu`` (optional in the bag: without it
    the log has no IMU keys, and a detector that needs them exits naming the key).
    """

    joint_states: str = "/joint_states"
    joint_states_des: str = "/joint_states_des"
    imu: str = "/imu"


DEFAULT_TOPICS = RosTopics()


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


def gravity_from_accelerometer(
    t: np.ndarray, imu_acc_b: np.ndarray, time_constant_s: float = GRAVITY_FROM_ACC_S
) -> np.ndarray:
    """Gravity direction in B from the accelerometer, for logs without an attitude estimate.

    The specific force is f = a − g; where the trunk's acceleration a averages
    out, the low-passed −f points along g. A causal first-order low-pass
    (SPEC §10's filter, RC = ``time_constant_s``) of −f, normalised. Good on
    level and gently sloped ground at walking accelerations; it lags fast
    attitude changes by about the time constant.

    Args:
      t: (T,) sample times [s].
      imu_acc_b: (T, 3) specific force in B [m/s²].
      time_constant_s: RC of the low-pass [s].

    Returns:
      (T, 3) unit gravity directions in B.
    """
    out = np.empty_like(imu_acc_b)
    y = -imu_acc_b[0]
    out[0] = y
    dt = np.diff(t)
    a = dt / (time_constant_s + dt)
    for k in range(1, len(t)):
        y = y + a[k - 1] * (-imu_acc_b[k] - y)
        out[k] = y
    scale = np.max(np.abs(out), axis=-1, keepdims=True)
    scaled = out / np.where(scale > 0, scale, 1.0)
    norm = np.linalg.norm(scaled, axis=-1, keepdims=True)
    down = np.array([0.0, 0.0, -1.0])  # no specific force to tell (free fall): level ground
    return np.where(norm > 0, scaled / np.where(norm > 0, norm, 1.0), down)


def _robot(robot):
    """The robot whose kinematics joint-level logs need (None: ``robots.DEFAULT``)."""
    if robot is not None:
        return robot
    from jaxslip import robots

    return robots.load(robots.DEFAULT)


def normalize_log(
    raw: dict,
    source: str,
    robot=None,
    contact_f_min: float | None = None,
    notes: list | None = None,
) -> dict[str, np.ndarray]:
    """Validates a dict of SPEC §10/§11 log arrays; adds what the robot's model derives.

    Args:
      raw: mapping of names to arrays, as in an NPZ log.
      source: the file name, for error messages.
      robot: the ``jaxslip.robots.Robot`` whose kinematics and contact model turn
        joint-level arrays into foot level (a config's robot needs no MuJoCo);
        None: ``robots.DEFAULT``, loaded only if needed.
      contact_f_min: the contact model when contact is estimated from ``tau``: F_min
        [N] of the quasi-static estimate, or ``model.contact.ContactParams`` of the
        dynamic one (a config's ``Config.contact_model``); None: the robot's F_min.
      notes: a list to which what was estimated rather than read is appended.

    Returns:
      The validated log dict (see the module docstring).

    Raises:
      InputError: naming ``source`` and the field at fault.
    """
    notes = [] if notes is None else notes
    if "t" not in raw:
        _fail(source, "t", "missing")
    t = np.asarray(raw["t"])
    if t.ndim != 1 or t.shape[0] < 2:
        _fail(source, "t", f"must be (T,) with T >= 2 samples, got shape {t.shape}")
    n = t.shape[0]
    if t.dtype.kind in "mM":  # timedelta64 / datetime64
        if np.any(np.isnat(t)):
            _fail(source, "t", f"NaT at {_sample('t', np.argwhere(np.isnat(t))[0])}")
        t = _seconds(t, source, notes)
    else:
        integer = np.issubdtype(t.dtype, np.integer)
        t = _seconds(_array(raw, "t", (n,), source, dtype=t.dtype if integer else np.float64),
                     source, notes)  # fmt: skip
    steps = np.diff(t)
    if not np.all(steps > 0):
        k = int(np.argmax(~(steps > 0))) + 1
        _fail(
            source,
            "t",
            f"not strictly increasing at index {k} ({float(t[k - 1])!r} -> {float(t[k])!r})",
        )
    out = {"t": t}
    if "robot" in raw:
        name = np.asarray(raw["robot"])
        if name.shape != () or name.dtype.kind not in "US":
            _fail(source, "robot", "must be the robot's name (a string)")
        out["robot"] = np.asarray(str(name))
    for key in (*JOINT_KEYS, "tau"):
        if key in raw:
            out[key] = _array(raw, key, (n, schema.NUM_JOINTS), source)
    for key in FOOT_KEYS:
        if key in raw:
            out[key] = _array(raw, key, (n, 4, 3), source)
    missing_feet = [k for k in FOOT_KEYS if k not in out and _has_joints_for(k, out)]
    if missing_feet:
        out.update(_feet_from_joints(out, missing_feet, _robot(robot)))
    for key in IMU_KEYS:  # IMU readings (SPEC §11), passed through
        if key in raw:
            out[key] = _array(raw, key, (n, 3), source)
    check_plausible(out, source, robot if robot is not None or not missing_feet else _robot(None))
    if ORIENTATION_KEY in raw:
        quat = _array(raw, ORIENTATION_KEY, (n, 4), source)
        if not np.all(np.any(quat != 0, axis=-1)):
            _fail(source, ORIENTATION_KEY, "must be non-zero quaternions (w, x, y, z)")
        out[ORIENTATION_KEY] = _directions(quat, source, ORIENTATION_KEY)
    if "gravity_b" in raw:
        out["gravity_b"] = _directions(_array(raw, "gravity_b", (n, 3), source), source,
                                       "gravity_b")  # fmt: skip
    elif ORIENTATION_KEY in out:
        out["gravity_b"] = -rotations.quat_to_mat(out[ORIENTATION_KEY])[:, 2, :]
        notes.append("gravity_b: from the attitude estimate base_quat_w")
    elif "imu_acc_b" in out and "imu_gyro_b" in out:  # an attitude filter, gyro + accelerometer
        from jaxslip.estimate import attitude

        out["gravity_b"] = attitude.gravity_from_imu(t, out["imu_gyro_b"], out["imu_acc_b"])
        notes.append(f"gravity_b: not in the log; estimated by an attitude filter from the gyro "
                     f"and the accelerometer (jaxslip.estimate.attitude: a "
                     f"{attitude.ACC_TIME_CONSTANT_S:g} s accelerometer correction, off where its "
                     f"norm is {attitude.ACC_ZERO_WEIGHT_MPS2:g} m/s² or more from g)")  # fmt: skip
    elif "imu_acc_b" in out:  # no gyro: the accelerometer alone
        out["gravity_b"] = gravity_from_accelerometer(t, out["imu_acc_b"])
        notes.append(f"gravity_b: not in the log; estimated from the accelerometer "
                     f"({GRAVITY_FROM_ACC_S:g} s low-pass of the specific force)")  # fmt: skip
    if "stance_planned" in raw:
        out["stance_planned"] = _bool_array(raw, "stance_planned", n, source)
    if "contact" in raw:
        out["contact"] = _bool_array(raw, "contact", n, source)
    elif all(k in out for k in ("q", "qd", "tau")):
        from jaxslip.model import contact

        rb = _robot(robot)
        f_min = rb.contact_f_min_n if contact_f_min is None else contact_f_min
        if isinstance(f_min, contact.ContactParams):  # SPEC §3's dynamic estimate
            normal, height, out["contact"] = _dynamic_contact(out, f_min, rb)
            out["contact_normal_n"] = normal
            low = height < float(f_min.height_max_m)  # contact.gate_ratio, in float64
            out["contact_force_ratio"] = np.where(low, normal, 0.0) / float(f_min.f_on_n)
            planned = " and the planned stance" if "stance_planned" in out else ""
            notes.append(f"contact: estimated from the leg dynamics, foot height{planned} "
                         f"(touch-down {float(f_min.f_on_n):g} N)")  # fmt: skip
        else:
            out["grf_b"], out["contact"] = _estimate_contact(out, out.get("gravity_b"), f_min, rb)
            out["contact_force_ratio"] = contact.force_ratio(out["grf_b"], f_min)
            notes.append(f"contact: estimated from the joint torques (F_min {f_min:g} N)")
    return out


def _bool_array(raw, key, n, source) -> np.ndarray:
    arr = _array(raw, key, (n, 4), source)
    if not np.all((arr == 0) | (arr == 1)):
        _fail(source, key, "must be boolean (0 or 1)")
    return arr.astype(bool)


def _has_joints_for(foot_key: str, arrays: dict) -> bool:
    """Whether the joint-level arrays that give ``foot_key`` are there."""
    src = FOOT_FROM_JOINTS[foot_key]
    need = ("q",) if src == "q" else ("q_des",) if src == "q_des" else (
        ("q", "qd") if src == "qd" else ("q_des", "qd_des"))  # fmt: skip
    return all(k in arrays for k in need)


@functools.cache
def _jitted(robot):
    """The jit-compiled model functions the readers use, for one robot (built on first use)."""
    import jax

    from jaxslip.model import contact, kinematics

    def estimate(q, qd, tau, gravity_b, f_min):
        return contact.estimate_contact(robot, q, qd, tau, gravity_b, f_min)

    def dynamic(log, params):
        contact_b, normal, height, _ = contact.dynamic_contact(robot, params, log)
        return normal, height, contact_b

    return (
        kinematics.jitted_feet_b(robot),
        jax.jit(estimate, static_argnames=("f_min",)),
        jax.jit(dynamic),
    )


def _feet_from_joints(arrays: dict, keys: list[str], robot) -> dict[str, np.ndarray]:
    import jax

    feet = _jitted(robot)[0]
    out = {}
    with jax.enable_x64(True):
        for q_key, qd_key, pos_key, vel_key in (("q", "qd", "foot_pos_b", "foot_vel_b"),
                                                ("q_des", "qd_des", "foot_pos_des_b",
                                                 "foot_vel_des_b")):  # fmt: skip
            if pos_key not in keys and vel_key not in keys:
                continue
            qd = arrays.get(qd_key, np.zeros_like(arrays[q_key]))
            pos, vel = feet(arrays[q_key], qd)
            if pos_key in keys:
                out[pos_key] = np.asarray(pos)
            if vel_key in keys:
                out[vel_key] = np.asarray(vel)
    return out


def _dynamic_contact(arrays: dict, params, robot):
    """(normal force [N], foot height [m], contact bool), (T, 4) each: ``dynamic_contact``."""
    import jax

    keys = ("t", "q", "qd", "tau", "gravity_b", "stance_planned")
    with jax.enable_x64(True):
        log = {k: np.asarray(arrays[k], np.float64) for k in keys if k in arrays}
        normal, height, contact = _jitted(robot)[2](log, tuple(np.float64(p) for p in params))
        return np.asarray(normal), np.asarray(height), np.asarray(contact, bool)


def _estimate_contact(arrays: dict, gravity_b, f_min: float, robot):
    import jax

    estimate = _jitted(robot)[1]
    with jax.enable_x64(True):
        force, contact = estimate(
            arrays["q"], arrays["qd"], arrays["tau"], gravity_b, f_min=float(f_min)
        )
        return np.asarray(force), np.asarray(contact, bool)


def read_npz(path: str | os.PathLike, robot=None, contact_f_min: float | None = None,
             notes: list | None = None) -> dict:  # fmt: skip
    """Reads a SPEC §10 ``.npz`` robot log (see the module docstring)."""
    source = os.fspath(path)
    try:
        with open(source, "rb") as f:
            magic = f.read(6)
    except OSError as err:
        _fail(source, None, f"cannot read NPZ log: {err.strerror or err}")
    if magic.startswith(b"\x93NUMPY"):
        _fail(source, None, "a single .npy array, not an NPZ log of named arrays: write the "
              "log with numpy.savez(path, t=..., q=..., ...)")  # fmt: skip
    if not magic.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        _fail(
            source,
            None,
            "not an NPZ file (a zip of named .npy arrays, as numpy.savez "
            "writes): " + ("it is empty" if not magic else f"it starts with {magic!r}"),
        )
    try:
        with np.load(source, allow_pickle=False) as data:
            raw = {}
            for key in data.files:
                try:
                    raw[key] = data[key]
                except ValueError as err:
                    _fail(source, key, f"unreadable array ({err})")
    except InputError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error,
            NotImplementedError) as err:  # fmt: skip
        _fail(source, None, f"cannot read NPZ log: {err}")
    except MemoryError:
        _fail(source, None, "cannot read NPZ log: an array's header asks for more memory "
              "than there is (a corrupt file?)")  # fmt: skip
    return normalize_log(raw, source, robot, contact_f_min, notes)


def csv_columns(name: str) -> list[str]:
    """CSV column names of log array ``name`` (e.g. ``csv_columns("q")``)."""
    return schema.csv_columns(name)


def read_csv(path: str | os.PathLike, robot=None, contact_f_min: float | None = None,
             notes: list | None = None) -> dict:  # fmt: skip
    """Reads a CSV robot log with the column names of the module docstring."""
    source = os.fspath(path)
    try:
        with open(source, encoding="utf-8") as f:
            header = f.readline().strip()
            lines = f.read().splitlines()
    except (OSError, UnicodeDecodeError) as err:
        _fail(source, None, f"cannot read CSV log: {getattr(err, 'strerror', None) or err}")
    if not header:
        _fail(source, None, "empty CSV file (expected a header row)")
    names = [c.strip() for c in header.split(",")]
    if len(set(names)) != len(names):
        dup = next(c for c in names if names.count(c) > 1)
        _fail(source, dup, "duplicate column")
    rows, line_numbers = [], []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        line_numbers.append(i + 2)
        cells = line.split(",")
        if len(cells) != len(names):
            _fail(source, f"row {i + 2}", f"has {len(cells)} cells, header has {len(names)}")
        try:
            rows.append([float(c) if c.strip() else np.nan for c in cells])
        except ValueError:
            bad = next(j for j, c in enumerate(cells) if not _is_float(c))
            _fail(source, names[bad], f"not a number in row {i + 2}: {cells[bad].strip()!r}")
    data = np.asarray(rows, dtype=np.float64).reshape(len(rows), len(names))
    known = [j for j, c in enumerate(names) if c in _CSV_NAMES]
    if not np.all(np.isfinite(data[:, known])):
        r, k = np.argwhere(~np.isfinite(data[:, known]))[0]
        j = known[k]
        what = (
            "an empty cell"
            if not lines[line_numbers[r] - 2].split(",")[j].strip()
            else "NaN or inf"
        )
        _fail(source, names[j], f"{what} in row {line_numbers[r]} (sample {r})")
    col = {c: j for j, c in enumerate(names)}
    raw = {}
    for key in ("t", *CSV_KEYS):
        cols = csv_columns(key)
        present = [c in col for c in cols]
        if not any(present):
            continue
        if not all(present):
            _fail(source, cols[present.index(False)], f"missing column (needed for {key})")
        arr = data[:, [col[c] for c in cols]]
        raw[key] = arr[:, 0] if key == "t" else arr.reshape((len(rows),) + schema.shape(key))
    return normalize_log(raw, source, robot, contact_f_min, notes)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return bool(not text.strip())
    return True


def _norm_name(name: str) -> str:
    return name.lower().removesuffix("_joint").replace("-", "_").replace(" ", "_")


def joint_order(names: list[str], robot, source: str, topic: str) -> list[int]:
    """Indices into ``names`` of the robot's 12 joints in jaxslip's order.

    A joint matches the robot's own name (``robot.joint_names``) or jaxslip's
    role name (``LF_HAA``), with or without ``_joint``, case-insensitive.

    Raises:
      InputError: a joint of the robot is not among ``names`` (naming it).
    """
    norm = [_norm_name(n) for n in names]
    order = []
    roles = [f"{leg}_{j}".lower() for leg in schema.LEGS for j in schema.JOINT_ROLES]
    for own, role in zip(robot.joint_names, roles, strict=True):
        for key in (_norm_name(own), role):
            if key in norm:
                order.append(norm.index(key))
                break
        else:
            _fail(source, f"{topic}.name", f"joint {own!r} of robot {robot.name!r} not found "
                  f"in {names}")  # fmt: skip
    return order


def _read_joint_states(reader, connections, source, topic, fields, robot):
    times, values = [], {f: [] for f in fields}
    order, names = None, None
    for conn, stamp_ns, raw in reader.messages(connections=connections):
        msg = reader.deserialize(raw, conn.msgtype)
        if order is None or list(msg.name) != names:
            names = list(msg.name)
            order = joint_order(names, robot, source, topic)
        sec = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        times.append(sec if sec > 0 else stamp_ns * 1e-9)
        for f in fields:
            arr = np.asarray(getattr(msg, f), np.float64)
            if arr.shape[0] != len(msg.name):
                _fail(
                    source, f"{topic}.{f}", f"has {arr.shape[0]} values for {len(msg.name)} joints"
                )
            values[f].append(arr[order])
    if not times:
        _fail(source, topic, "no messages on this topic")
    return np.asarray(times), {f: np.stack(v) for f, v in values.items()}


def read_rosbag(
    path: str | os.PathLike,
    topics: RosTopics = DEFAULT_TOPICS,
    robot=None,
    contact_f_min: float | None = None,
    notes: list | None = None,
) -> dict:
    """Reads a ROS1 ``.bag`` or ROS2 bag folder log (see the module docstring)."""
    source = os.fspath(path)
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        _fail(source, None, "reading ROS bags needs the 'rosbags' package (pip install rosbags)")
    rb = _robot(robot)
    notes = [] if notes is None else notes
    try:
        with AnyReader([Path(source)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as rd:
            by_topic = {}
            for conn in rd.connections:
                by_topic.setdefault(conn.topic, []).append(conn)
            if topics.joint_states not in by_topic:
                _fail(source, topics.joint_states,
                      f"topic not in bag (topics: {sorted(by_topic)})")  # fmt: skip
            for topic in (topics.joint_states, topics.joint_states_des):
                if topic in by_topic:
                    msgtype = by_topic[topic][0].msgtype
                    if not msgtype.endswith("JointState"):
                        _fail(source, topic, f"must be sensor_msgs/JointState, not {msgtype}")
            act_topic, des_topic = topics.joint_states, topics.joint_states_des
            fields = ("position", "velocity", "effort")
            t, act = _read_joint_states(rd, by_topic[act_topic], source, act_topic, fields, rb)
            des = None
            if des_topic in by_topic:
                fields = ("position", "velocity")
                des = _read_joint_states(rd, by_topic[des_topic], source, des_topic, fields, rb)
            else:
                notes.append(f"{des_topic}: not in the bag (no desired joint states)")
            imu = None
            if topics.imu in by_topic:
                msgtype = by_topic[topics.imu][0].msgtype
                if not msgtype.endswith("Imu"):
                    _fail(source, topics.imu, f"must be sensor_msgs/Imu, not {msgtype}")
                imu = _read_imu(rd, by_topic[topics.imu], source, topics.imu)
    except InputError:
        raise
    except Exception as err:  # noqa: BLE001 - rosbags raises many types for broken bags
        _fail(source, None, f"cannot read ROS bag: {err}")
    raw = {"t": t, "q": act["position"], "qd": act["velocity"], "tau": act["effort"]}
    if des is not None:  # zero-order hold of the desired states at the measured stamps
        t_des, values = des
        raw = _hold(raw, t_des, {"q_des": values["position"], "qd_des": values["velocity"]})
    if imu is not None:  # zero-order hold of the IMU at the measured time stamps
        t_imu, values = imu
        raw = _hold(raw, t_imu, values)
    return normalize_log(raw, source, rb, contact_f_min, notes)


def _hold(raw: dict, t_src: np.ndarray, values: dict) -> dict:
    """``raw`` with ``values`` (sampled at ``t_src``) held at ``raw["t"]``, earlier rows dropped."""
    j = np.searchsorted(t_src, raw["t"], side="right") - 1
    keep = j >= 0
    out = {k: v[keep] for k, v in raw.items()}
    out.update({k: v[j[keep]] for k, v in values.items()})
    return out


def _read_imu(reader, connections, source, topic):
    """``sensor_msgs/Imu`` → times and (T, ...) gyro, specific force and, if set, the attitude."""
    times, gyro, acc, quat = [], [], [], []
    for conn, stamp_ns, raw in reader.messages(connections=connections):
        msg = reader.deserialize(raw, conn.msgtype)
        sec = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        times.append(sec if sec > 0 else stamp_ns * 1e-9)
        w, a, o = msg.angular_velocity, msg.linear_acceleration, msg.orientation
        gyro.append((w.x, w.y, w.z))
        acc.append((a.x, a.y, a.z))
        quat.append((o.w, o.x, o.y, o.z))  # ROS (x, y, z, w) -> SPEC (w, x, y, z)
    if not times:
        _fail(source, topic, "no messages on this topic")
    order = np.argsort(np.asarray(times), kind="stable")
    quat = np.asarray(quat, np.float64)[order]
    values = {
        "imu_gyro_b": np.asarray(gyro, np.float64)[order],
        "imu_acc_b": np.asarray(acc, np.float64)[order],
    }
    # an IMU without an attitude estimate publishes a zero orientation (ROS
    # convention: orientation_covariance[0] = -1); then gravity comes from the
    # accelerometer (normalize_log)
    if np.all(np.linalg.norm(quat, axis=-1) > 0):
        values[ORIENTATION_KEY] = quat
    return np.asarray(times)[order], values


def read_log(
    path: str | os.PathLike,
    *,
    topics: RosTopics = DEFAULT_TOPICS,
    robot=None,
    contact_f_min: float | None = None,
    notes: list | None = None,
) -> dict[str, np.ndarray]:
    """Reads a robot log of any supported format, chosen by its name.

    ``.npz`` → ``read_npz``, ``.csv`` → ``read_csv``, ``.bag`` or a folder
    (ROS2 bag) or ``.db3``/``.mcap`` → ``read_rosbag``.

    Args:
      path: the log.
      topics: ROS topic names.
      robot: the robot whose kinematics and contact model joint-level logs need
        (None: ``robots.DEFAULT``, loaded only if needed).
      contact_f_min: F_min [N] of the contact estimate (None: the robot's).
      notes: a list to which what was estimated rather than read is appended.

    Raises:
      InputError: unknown format, unreadable or invalid log.
    """
    source = os.fspath(path)
    if not os.path.exists(source):
        _fail(source, None, "no such file")
    suffix = Path(source).suffix.lower()
    if suffix == ".npz":
        return read_npz(source, robot, contact_f_min, notes)
    if suffix == ".csv":
        return read_csv(source, robot, contact_f_min, notes)
    if os.path.isdir(source) or suffix == ".bag":
        return read_rosbag(source, topics, robot, contact_f_min, notes)
    if suffix in (".db3", ".mcap"):
        return read_rosbag(os.path.dirname(os.path.abspath(source)), topics, robot,
                           contact_f_min, notes)  # fmt: skip
    _fail(source, None, "unknown log format (expected .npz, .csv, .bag or a ROS2 bag folder)")
