"""Reading a ROS bag robot log.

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

import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from jaxslip import schema
from jaxslip.errors import InputError
from jaxslip.logs.normalize import _robot, normalize_log
from jaxslip.logs.validate import _fail
from jaxslip.schema import ORIENTATION_KEY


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
