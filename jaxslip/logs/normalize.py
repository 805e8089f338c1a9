"""``normalize_log``: a reader's arrays validated, with what the robot's model derives.

Feet from the joints (``jaxslip.model.kinematics``), contact from the torques
(``jaxslip.model.contact``), gravity from the attitude, the IMU or the
accelerometer alone; the model is imported only when a log needs it.
"""

import functools

import numpy as np

from jaxslip import rotations, schema
from jaxslip.logs.validate import (
    _array,
    _bool_array,
    _directions,
    _fail,
    _sample,
    _seconds,
    check_plausible,
)
from jaxslip.schema import FOOT_FROM_JOINTS, FOOT_KEYS, IMU_KEYS, JOINT_KEYS, ORIENTATION_KEY

#: Time constant of the accelerometer low-pass that estimates gravity [s].
GRAVITY_FROM_ACC_S = 1.0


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
