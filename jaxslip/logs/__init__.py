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

``read_log`` picks the reader by the file's name; one module per part:

* ``npz_log``: ``read_npz``; ``csv_log``: ``read_csv`` and the CSV column
  names; ``ros_bag``: ``read_rosbag``, its topics (``RosTopics``) and joint
  matching (``joint_order``);
* ``normalize``: ``normalize_log``, what every reader ends with: the checks
  and what the robot's model derives (feet, contact, gravity);
* ``validate``: the checks of single arrays, time stamps and the
  plausibility limits (``check_plausible``).
"""

import os
from pathlib import Path

import numpy as np

from jaxslip import schema
from jaxslip.logs.csv_log import CSV_KEYS, csv_columns, read_csv
from jaxslip.logs.normalize import GRAVITY_FROM_ACC_S, gravity_from_accelerometer, normalize_log
from jaxslip.logs.npz_log import read_npz
from jaxslip.logs.ros_bag import DEFAULT_TOPICS, RosTopics, joint_order, read_rosbag
from jaxslip.logs.validate import (
    FOOT_REACH_FACTOR,
    FOOT_SPEED_MAX_MPS,
    IMU_ACC_MAX_MPS2,
    IMU_GYRO_MAX_RADPS,
    INTEGER_STAMP_UNITS,
    JOINT_MARGIN_RAD,
    JOINT_SPEED_MAX_RADPS,
    T_STEP_RANGE_S,
    TORQUE_LIMIT_FACTOR,
    _fail,
    check_plausible,
)
from jaxslip.schema import FOOT_KEYS, IMU_KEYS, JOINT_KEYS

#: Keys a log may carry besides ``t`` (``jaxslip.schema.LOG_KEYS``).
LOG_KEYS = tuple(schema.LOG_KEYS)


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


__all__ = [
    "CSV_KEYS",
    "DEFAULT_TOPICS",
    "FOOT_KEYS",
    "FOOT_REACH_FACTOR",
    "FOOT_SPEED_MAX_MPS",
    "GRAVITY_FROM_ACC_S",
    "IMU_ACC_MAX_MPS2",
    "IMU_GYRO_MAX_RADPS",
    "IMU_KEYS",
    "INTEGER_STAMP_UNITS",
    "JOINT_KEYS",
    "JOINT_MARGIN_RAD",
    "JOINT_SPEED_MAX_RADPS",
    "LOG_KEYS",
    "T_STEP_RANGE_S",
    "TORQUE_LIMIT_FACTOR",
    "RosTopics",
    "check_plausible",
    "csv_columns",
    "gravity_from_accelerometer",
    "joint_order",
    "normalize_log",
    "read_csv",
    "read_log",
    "read_npz",
    "read_rosbag",
]
