"""A robot in its world: kinematics, contact estimation, gait, controller, simulation.

Public face: ``foot_positions``, ``foot_velocities``, ``leg_jacobians``
(SPEC §2, §10) and the contact estimate from joint torques (SPEC §3), each
taking the robot (``jaxslip.robots.Robot``) first. These import no MuJoCo.
Simulation lives in ``jaxslip.model.simulate`` and ``jaxslip.model.scenarios``
(imported on demand: they load MJX).
"""

from jaxslip.model.contact import estimate_contact, estimate_grf, leg_bias_torques
from jaxslip.model.kinematics import foot_positions, foot_velocities, leg_jacobians

__all__ = [
    "estimate_contact",
    "estimate_grf",
    "foot_positions",
    "foot_velocities",
    "leg_bias_torques",
    "leg_jacobians",
]
