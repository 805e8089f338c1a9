"""The names, shapes, frames and units of every array a log or a dataset holds.

One table for every reader and writer: the robot-log readers (``jaxslip.logs``,
its CSV columns), the dataset loader (``jaxslip.tune.dataset``) and the
simulator's record (``jaxslip.model.simulate.Record``) all read their keys from
here. Imports nothing heavy (no JAX, no MuJoCo), so the runtime can use it on
a robot's computer.

Order conventions (SPEC §10, §13): legs LF, RF, LH, RH (jaxslip's order, whatever
a robot calls them); per leg three joints by role — hip abduction/adduction
(HAA), hip flexion/extension (HFE), knee (KFE); ``q`` is (..., 12) leg-major.
"""

from typing import NamedTuple

LEGS = ("LF", "RF", "LH", "RH")
NUM_LEGS = 4
JOINT_ROLES = ("HAA", "HFE", "KFE")
NUM_JOINTS = NUM_LEGS * len(JOINT_ROLES)
AXES = ("x", "y", "z")
QUAT = ("w", "x", "y", "z")


class Key(NamedTuple):
    """One per-sample array: its shape after the time axis, frame, unit and meaning.

    ``layout`` names how its components are spelt in CSV columns
    (``csv_columns``): ``"foot3"`` (leg × axis), ``"joint"`` (leg × joint role),
    ``"leg"``, ``"axis"``, ``"quat"`` or ``"scalar"``.
    """

    shape: tuple[int, ...]
    layout: str
    frame: str
    unit: str
    doc: str


_LAYOUT_SHAPES = {
    "foot3": (NUM_LEGS, 3),
    "joint": (NUM_JOINTS,),
    "leg": (NUM_LEGS,),
    "axis": (3,),
    "quat": (4,),
    "scalar": (),
}


def _key(layout, frame, unit, doc) -> Key:
    return Key(_LAYOUT_SHAPES[layout], layout, frame, unit, doc)


#: What a robot log may hold (SPEC §10, §11): besides ``t``, each per sample.
LOG_KEYS: dict[str, Key] = {
    "foot_pos_b": _key("foot3", "B", "m", "foot positions x_f^b"),
    "foot_vel_b": _key("foot3", "B", "m/s", "foot velocities relative to the trunk"),
    "foot_pos_des_b": _key("foot3", "B", "m", "desired foot positions (controller)"),
    "foot_vel_des_b": _key("foot3", "B", "m/s", "desired foot velocities (controller)"),
    "q": _key("joint", "-", "rad", "measured joint angles"),
    "qd": _key("joint", "-", "rad/s", "measured joint velocities"),
    "q_des": _key("joint", "-", "rad", "desired joint angles (controller)"),
    "qd_des": _key("joint", "-", "rad/s", "desired joint velocities (controller)"),
    "tau": _key("joint", "-", "Nm", "measured joint torques"),
    "contact": _key("leg", "-", "bool", "contact alpha (else estimated from tau)"),
    "gravity_b": _key("axis", "B", "1", "unit gravity direction (attitude estimate)"),
    "imu_gyro_b": _key("axis", "B", "rad/s", "IMU gyroscope"),
    "imu_acc_b": _key("axis", "B", "m/s^2", "IMU accelerometer: specific force a - g"),
    "base_quat_w": _key("quat", "B->W", "1", "attitude estimate (w, x, y, z)"),
    "stance_planned": _key("leg", "-", "bool", "the controller's planned stance"),
}

#: What a simulated rollout may record besides the log keys (ground truth, SPEC §8).
TRUTH_KEYS: dict[str, Key] = {
    "contact_true": _key("leg", "-", "bool", "true contact (normal force above threshold)"),
    "contact_force_n": _key("leg", "-", "N", "true normal contact force"),
    "foot_vel_w": _key("foot3", "W", "m/s", "true contact-point velocity"),
    "slip_label": _key("leg", "-", "bool", "ground-truth slip label"),
    "foot_mu": _key("leg", "-", "1", "friction coefficient under each foot"),
    "base_pos_w": _key("axis", "W", "m", "true trunk position"),
    "base_quat_w": _key("quat", "B->W", "1", "true trunk orientation (w, x, y, z)"),
    "base_vel_w": _key("axis", "W", "m/s", "true trunk velocity"),
}

#: What the readers derive where they estimate contact from the joint torques (SPEC §3):
#: not read from a log (the estimated contact is ||F|| > F_min).
DERIVED_KEYS: dict[str, Key] = {
    "contact_force_ratio": _key("leg", "-", "1", "||F|| / F_min of the torque contact estimate"),
}

#: The foot-level inputs of the thesis detector (SPEC §10).
FOOT_KEYS = ("foot_pos_b", "foot_vel_b", "foot_pos_des_b", "foot_vel_des_b")
#: Measured foot states (what joint encoders give through the kinematics).
MEASURED_FOOT_KEYS = ("foot_pos_b", "foot_vel_b")
#: Desired foot states (what the controller gives).
DESIRED_FOOT_KEYS = ("foot_pos_des_b", "foot_vel_des_b")
#: Joint-level states: measured, then desired.
JOINT_KEYS = ("q", "qd", "q_des", "qd_des")
MEASURED_JOINT_KEYS = ("q", "qd")
DESIRED_JOINT_KEYS = ("q_des", "qd_des")
#: The joint-level source of each foot-level key.
FOOT_FROM_JOINTS = {
    "foot_pos_b": "q",
    "foot_vel_b": "qd",
    "foot_pos_des_b": "q_des",
    "foot_vel_des_b": "qd_des",
}
IMU_KEYS = ("imu_gyro_b", "imu_acc_b")
ORIENTATION_KEY = "base_quat_w"

#: Every key a dataset array may have, with its per-sample shape.
ALL_KEYS: dict[str, Key] = {**LOG_KEYS, **TRUTH_KEYS, **DERIVED_KEYS}


def shape(name: str) -> tuple[int, ...]:
    """Per-sample shape of a log or dataset key (KeyError if unknown)."""
    return ALL_KEYS[name].shape


def csv_columns(name: str) -> list[str]:
    """CSV column names of array ``name`` (``t``; ``q_LF_HAA``; ``foot_pos_b_RH_z``; ...)."""
    if name == "t":
        return ["t"]
    layout = ALL_KEYS[name].layout
    suffixes = {
        "foot3": [f"{leg}_{ax}" for leg in LEGS for ax in AXES],
        "joint": [f"{leg}_{j}" for leg in LEGS for j in JOINT_ROLES],
        "leg": list(LEGS),
        "axis": list(AXES),
        "quat": list(QUAT),
    }[layout]
    return [f"{name}_{s}" for s in suffixes]


__all__ = [
    "ALL_KEYS",
    "AXES",
    "DERIVED_KEYS",
    "DESIRED_FOOT_KEYS",
    "DESIRED_JOINT_KEYS",
    "FOOT_FROM_JOINTS",
    "FOOT_KEYS",
    "IMU_KEYS",
    "JOINT_KEYS",
    "JOINT_ROLES",
    "LEGS",
    "LOG_KEYS",
    "MEASURED_FOOT_KEYS",
    "MEASURED_JOINT_KEYS",
    "NUM_JOINTS",
    "NUM_LEGS",
    "ORIENTATION_KEY",
    "TRUTH_KEYS",
    "Key",
    "csv_columns",
    "shape",
]
