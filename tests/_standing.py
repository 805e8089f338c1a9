"""A joint-PD standing controller for HyQ in C MuJoCo, with logged ground truth.

Test helper (not library code). The controller is

    tau = Kp (q* - q) - Kd qd + qfrc_bias_legs - sum_i J_i^T F_i*,

where qfrc_bias_legs are MuJoCo's full (floating-base) bias torques of the
legs and F_i* a weighted minimum-norm set of foot forces that carries the
robot's weight with zero moment about the COM. The weight w_i of foot i
(``load``) scales its share; w_i = 0 means F_i* = 0 (swing). It uses the
simulator's privileged state and MuJoCo's own kinematics (also for the IK),
so it is independent of ``jaxslip.model``'s JAX code.

Per step the log holds the sensor values the estimator sees (q, qd, actuator
torques, gravity direction in B) and the truth at the same instant (per-foot
contact force in B, normal force, generalised accelerations and the terms
the estimator neglects).
"""

from collections.abc import Callable

import mujoco
import numpy as np

from jaxslip import robots

HYQ = robots.load("hyq")

KP = 300.0
KD = 8.0
CONTACT_NORMAL_MIN_N = 1.0  # true contact: normal force above this [N]
THREE_LEG_SHIFT_B = (-0.11, -0.075, 0.0)  # trunk shift before lifting LF [m]


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def _feet_b(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> np.ndarray:
    """Foot sites (4, 3) in B for joint angles q, with the trunk at the origin."""
    data.qpos[:] = 0.0
    data.qpos[3] = 1.0
    data.qpos[7:] = q
    mujoco.mj_kinematics(model, data)
    return np.array([data.site(s).xpos for s in HYQ.foot_sites])


def leg_ik(foot_b: np.ndarray, q0: np.ndarray, iters: int = 30) -> np.ndarray:
    """Joint angles (12,) that put the feet at foot_b (4, 3) in B (Newton on MuJoCo's FK)."""
    model = HYQ.mj_model()
    data = mujoco.MjData(model)
    jacp = np.zeros((3, model.nv))
    q = np.array(q0, dtype=np.float64)
    for _ in range(iters):
        err = foot_b - _feet_b(model, data, q)
        mujoco.mj_comPos(model, data)
        for i, site in enumerate(HYQ.foot_sites):
            mujoco.mj_jacSite(model, data, jacp, None, model.site(site).id)
            leg = slice(3 * i, 3 * i + 3)
            q[leg] += np.linalg.solve(jacp[:, 6:][:, leg], err[i])
    assert np.abs(foot_b - _feet_b(model, data, q)).max() < 1e-9
    lo, hi = (HYQ.joint_lower, HYQ.joint_upper)
    assert np.all(q > lo) and np.all(q < hi), "IK target outside joint limits"
    return q


def foot_forces(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """Per-foot contact force from the ground on the foot, in W [N], and normal force [N]."""
    ground = model.geom(HYQ.ground_geom).id
    feet = [model.geom(g).id for g in HYQ.foot_geoms]
    force_w = np.zeros((4, 3))
    normal = np.zeros(4)
    f6 = np.zeros(6)
    for c in range(data.ncon):
        con = data.contact[c]
        pair = (con.geom1, con.geom2)
        if ground not in pair:
            continue
        other = pair[1] if pair[0] == ground else pair[0]
        if other not in feet:
            continue
        i = feet.index(other)
        mujoco.mj_contactForce(model, data, c, f6)
        # f6[:3] is in the contact frame (rows of con.frame), normal first;
        # it is the force geom1 exerts on geom2.
        f_w = con.frame.reshape(3, 3).T @ f6[:3]
        force_w[i] += f_w if con.geom2 == other else -f_w
        normal[i] += f6[0]
    return force_w, normal


def _stance_forces(model, data, load: np.ndarray) -> np.ndarray:
    """Weighted min-norm foot forces (4, 3) in W: total weight, zero moment about the COM."""
    mass = model.body_subtreemass[0]
    com = data.subtree_com[0]
    feet = np.array([data.site(s).xpos for s in HYQ.foot_sites])
    a = np.zeros((6, 12))
    for i in range(4):
        r = feet[i] - com
        a[:3, 3 * i : 3 * i + 3] = np.eye(3)
        a[3:, 3 * i : 3 * i + 3] = [[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]]
    b = np.concatenate([-mass * model.opt.gravity, np.zeros(3)])
    w = np.repeat(np.maximum(load, 0.0), 3)
    aw = a * w
    return (w * (a.T @ np.linalg.solve(aw @ a.T, b))).reshape(4, 3)


def rollout(
    schedule: Callable[[float], tuple[np.ndarray, np.ndarray]],
    duration_s: float,
    kp: float = KP,
    kd: float = KD,
) -> dict[str, np.ndarray]:
    """Simulates HyQ under the standing controller; schedule(t) -> (q* (12,), load (4,)).

    Returns a dict of per-step arrays (T, ...): q, qd, tau [Nm] (actuator
    force), gravity_b (unit, in B), force_b (true per-foot GRF in B [N]),
    normal (true normal force [N]), contact (true contact, bool), and the
    neglected terms, legs' rows [Nm]: bias_full (MuJoCo's floating-base
    qfrc_bias), inertial (M qacc), passive (qfrc_passive, joint damping),
    constraint (qfrc_constraint, the contact forces at the contact points);
    base_acc (6,) trunk qacc (linear [m/s^2] in W, angular [rad/s^2] in B).
    """
    model = HYQ.mj_model()
    data = mujoco.MjData(model)
    data.qpos[2] = HYQ.nominal_height_m
    data.qpos[7:] = HYQ.q_nominal
    mujoco.mj_forward(model, data)
    n = int(round(duration_s / model.opt.timestep))
    jacp = np.zeros((3, model.nv))
    keys = "t q qd tau gravity_b force_b normal bias_full inertial passive constraint base_acc"
    log = {k: [] for k in keys.split()}
    mqacc = np.zeros(model.nv)
    for step in range(n):
        t = step * model.opt.timestep
        mujoco.mj_step1(model, data)  # kinematics, contacts, bias at time t
        q_des, load = schedule(t)
        forces_w = _stance_forces(model, data, load)
        tau_ff = data.qfrc_bias[6:].copy()
        for i, site in enumerate(HYQ.foot_sites):
            mujoco.mj_jacSite(model, data, jacp, None, model.site(site).id)
            tau_ff -= jacp[:, 6:].T @ forces_w[i]
        q, qd = data.qpos[7:].copy(), data.qvel[6:].copy()
        data.ctrl[:] = np.clip(kp * (q_des - q) - kd * qd + tau_ff, -150.0, 150.0)
        rot_wb = data.xmat[model.body("trunk").id].reshape(3, 3).copy()
        bias_full = data.qfrc_bias[6:].copy()
        mujoco.mj_step2(model, data)  # forces and accelerations at time t, then integrate
        force_w, normal = foot_forces(model, data)
        mujoco.mj_mulM(model, data, mqacc, data.qacc)
        log["t"].append(t)
        log["q"].append(q)
        log["qd"].append(qd)
        log["tau"].append(data.actuator_force.copy())
        log["gravity_b"].append(rot_wb.T @ np.array([0.0, 0.0, -1.0]))
        log["force_b"].append(force_w @ rot_wb)  # rows: R^T f
        log["normal"].append(normal)
        log["bias_full"].append(bias_full)
        log["inertial"].append(mqacc[6:].copy())
        log["passive"].append(data.qfrc_passive[6:].copy())
        log["constraint"].append(data.qfrc_constraint[6:].copy())
        log["base_acc"].append(data.qacc[:6].copy())
    out = {k: np.asarray(v) for k, v in log.items()}
    out["contact"] = out["normal"] > CONTACT_NORMAL_MIN_N
    return out


def nominal_feet_b() -> np.ndarray:
    """Foot positions (4, 3) in B at Q_NOMINAL [m]."""
    model = HYQ.mj_model()
    return _feet_b(model, mujoco.MjData(model), HYQ.q_nominal)


def four_leg_schedule(t: float) -> tuple[np.ndarray, np.ndarray]:
    """Stand on four feet at Q_NOMINAL."""
    del t
    return HYQ.q_nominal, np.ones(4)


def three_leg_schedule(
    shift_b: tuple[float, float, float] = THREE_LEG_SHIFT_B,
    lift_m: float = 0.08,
    t_shift: tuple[float, float] = (0.3, 1.3),
    t_unload: tuple[float, float] = (1.3, 1.45),
    t_lift: tuple[float, float] = (1.35, 1.65),
    leg: int = 0,
) -> Callable[[float], tuple[np.ndarray, np.ndarray]]:
    """Shift the trunk by shift_b in B, unload leg `leg`, lift its foot by lift_m.

    Times are (start, end) of smooth ramps [s]. The default shift moves the
    COM from (0.04, 0.015) to about (-0.07, -0.06) m in B, ~0.08 m inside the
    RF-LH-RH support triangle. Faster shifts or unloading (<= 0.5 s / 0.05 s)
    make this PD-stiff robot rock over the RF-LH diagonal and fall.
    """
    shifted = nominal_feet_b() - np.asarray(shift_b)
    lifted = shifted.copy()
    lifted[leg, 2] += lift_m
    q_shift = leg_ik(shifted, HYQ.q_nominal)
    q_lift = leg_ik(lifted, q_shift)

    def schedule(t: float) -> tuple[np.ndarray, np.ndarray]:
        s = _smoothstep((t - t_shift[0]) / (t_shift[1] - t_shift[0]))
        u = _smoothstep((t - t_unload[0]) / (t_unload[1] - t_unload[0]))
        v = _smoothstep((t - t_lift[0]) / (t_lift[1] - t_lift[0]))
        q_des = (1 - s) * HYQ.q_nominal + s * ((1 - v) * q_shift + v * q_lift)
        load = np.ones(4)
        load[leg] = 1.0 - u
        return q_des, load

    return schedule
