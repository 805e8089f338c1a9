"""The robot in its world: HyQ model, kinematics, contact estimation, simulation.

Public face (SPEC §10): ``hyq_model``, ``foot_positions``, ``foot_velocities``;
the leg Jacobians and the contact estimate from joint torques (SPEC §3).
Simulation lives in ``jaxslip.model.simulate`` and ``jaxslip.model.scenarios``
(imported on demand: they load MJX).
"""

from jaxslip.model.contact import estimate_contact, estimate_grf, leg_bias_torques
from jaxslip.model.hyq import FOOT_SITES, JOINT_NAMES, LEGS, Q_NOMINAL, hyq_model
from jaxslip.model.kinematics import foot_positions, foot_velocities, leg_jacobians

__all__ = [
    "FOOT_SITES",
    "JOINT_NAMES",
    "LEGS",
    "Q_NOMINAL",
    "estimate_contact",
    "estimate_grf",
    "foot_positions",
    "foot_velocities",
    "hyq_model",
    "leg_bias_torques",
    "leg_jacobians",
]
