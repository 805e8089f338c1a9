"""The robot in its world: HyQ model, kinematics, contact estimation, simulation."""

from jaxslip.model.hyq import FOOT_SITES, JOINT_NAMES, LEGS, Q_NOMINAL, hyq_model
from jaxslip.model.kinematics import foot_positions, foot_velocities, leg_jacobians

__all__ = [
    "FOOT_SITES",
    "JOINT_NAMES",
    "LEGS",
    "Q_NOMINAL",
    "foot_positions",
    "foot_velocities",
    "hyq_model",
    "leg_jacobians",
]
