"""C MuJoCo as the referee of the MJX and MuJoCo Warp rollouts (issue 31).

``closed_loop`` is the C MuJoCo counterpart of ``simulate`` for any robot:
the same planner and controller (the jitted JAX functions, in full float32
as ``simulate.step``), each foot geom's friction set from the patch map
under it exactly as ``simulate.step`` does, and the same ground truth: the
normal force of each foot from ``mj_contactForce`` after the step, the
contact-point velocity before it, the SPEC §8 labels from both, and the same
fall rule (``records.record``'s ``ok``). It steps one rollout in a Python
loop, float64, the solver settings of the C model it is given.

The label-statistics rule that referees the rollouts against this loop's is
``jaxslip.referee``'s (it needs ``jaxslip.detect.metrics``, a floor above).

Importing this module loads MJX (through ``jaxslip.model.simulate``).
"""

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from jaxslip.model import controller, gait, kinematics, labels, records, simulate, terrain
from jaxslip.robots.robot import Robot


def foot_geom_ids(robot: Robot, model: mujoco.MjModel) -> list[int]:
    """The geom ids of the robot's four feet in ``model`` (LF, RF, LH, RH)."""
    return [model.geom(g).id for g in robot.foot_geoms]


def foot_normal_forces(
    robot: Robot, model: mujoco.MjModel, data: mujoco.MjData, foot_ids=None
) -> np.ndarray:
    """Each foot's normal force from its contacts with anything, from ``mj_contactForce``.

    Args:
      robot: the robot.
      model: the C model.
      data: its data after a step (the step's contacts and their forces).
      foot_ids: ``foot_geom_ids(robot, model)`` if already known.

    Returns:
      (4,) normal forces [N] (contacts with dist <= 0 only, as MJX's read-out).
    """
    foot_ids = foot_geom_ids(robot, model) if foot_ids is None else foot_ids
    out = np.zeros(4)
    force = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        for leg, g in enumerate(foot_ids):
            if g in (c.geom1, c.geom2) and c.dist <= 0:
                mujoco.mj_contactForce(model, data, i, force)
                out[leg] += force[0]
    return out


@functools.cache
def _policy(robot: Robot):
    """One jitted control step of ``simulate.step``, for the state C MuJoCo gives.

    (params, ctrl_state, qpos, qvel, qfrc_bias, contact, t) ->
    (ctrl_state, [tau (12), foot mu (4), contact-point velocities in W (12),
    upright (1)] as one float32 vector: one transfer to the host per step).
    """

    @jax.jit
    def policy(params, ctrl_state, qpos, qvel, bias, contact, t):
        with jax.default_matmul_precision(simulate.MATMUL_PRECISION):
            q, qd = records.joints_of(robot, qpos, qvel)
            truth = controller.RobotState(
                base_pos_w=qpos[:3],
                base_quat_w=qpos[3:7],
                base_vel_w=qvel[:3],
                base_angvel_b=qvel[3:6],
                q=q,
                qd=qd,
                bias_legs=records._take(bias, robot.dof_index),
                contact=contact,
            )
            ref = gait.gait_reference(robot, params.gait, t)
            kin = kinematics.leg_kinematics(robot, q)
            ctrl_state, cmd = controller.control(
                robot, params.ctrl, ctrl_state, truth, ref, params.gait.base_height_m, kin
            )
            rot = controller.quat_to_mat(truth.base_quat_w)
            feet_w = truth.base_pos_w + kin.foot_pos @ rot.T
            mu = terrain.friction_at(params.terrain, feet_w[:, :2])
            vel_w = labels.contact_point_velocities_w(
                robot, truth.base_quat_w, truth.base_vel_w, truth.base_angvel_b, q, qd, kin
            )
            upright = records._upright(robot, truth.base_quat_w, truth.base_pos_w[2])
            out = jnp.concatenate(
                [cmd.tau, mu, vel_w.reshape(-1), upright.astype(jnp.float32)[None]]
            )
        return ctrl_state, out.astype(jnp.float32)

    return policy


def closed_loop(
    robot: Robot,
    params: simulate.RolloutParams,
    n_steps: int,
    model: mujoco.MjModel | None = None,
    set_foot_friction: bool = True,
    push=None,
    on_step=None,
    stop_when_fallen: bool = False,
) -> dict[str, np.ndarray]:
    """One rollout in C MuJoCo with the JAX planner and controller in the loop.

    Step k is ``simulate.step``'s: the controller reads the true state at t_k
    (float32, the contact flags of the last step's normal forces), each foot
    geom's friction is set from the patch map under it, C MuJoCo steps, and
    the foot normal forces of that step's solve (``foot_normal_forces``)
    give the next contact flags. The records refer to t_k as
    ``simulate.simulate_batch``'s do.

    Args:
      robot: the robot (its planner, controller, joint and actuator maps).
      params: unbatched ``simulate.RolloutParams`` without sim-to-real factors
        (``factors`` empty: the C model is the nominal robot).
      n_steps: steps to run.
      model: the C model (default: ``robot.mj_model()``; its solver settings
        are the referee's). Its foot friction is changed in place.
      set_foot_friction: set the foot geoms' friction from the patch map each
        step (the simulator's mechanism); False for models with real tiled patches.
      push: optional (start_step, stop_step, force_w (3,)) applied to the trunk.
      on_step: optional ``on_step(k, data, mu)``, called with the step's inputs
        set, just before ``mj_step``.
      stop_when_fallen: stop after the first step whose record is not fine
        (the rollout is then invalid; the arrays are that much shorter).

    Returns:
      dict of per-step arrays (T = the steps run): qpos, qvel (T, nq / nv), the
      state at t_k; tau (T, 12), the commanded joint torques; contact_force_n
      (T, 4); foot_vel_w (T, 4, 3), the contact-point velocities; foot_mu (T, 4);
      foot_pos_w (T, 4, 3), MuJoCo's foot geom centres when the step starts
      (from the previous step's kinematics; the first, from ``mj_forward``);
      contact_true, slip_label (T, 4) bool, SPEC §8; ok (T,) bool, the step's
      record is fine (upright, finite, no MuJoCo divergence reset); and valid
      () bool, every step was fine and all ``n_steps`` ran.

    Raises:
      ValueError: ``params`` has sim-to-real factors, or ``n_steps`` < 1.
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be at least 1, not {n_steps}")
    if params.factors:
        raise ValueError(
            f"the C closed loop simulates the nominal robot; params has factors "
            f"{sorted(params.factors)}"
        )
    model = robot.mj_model() if model is None else model
    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(simulate.initial_qpos(robot, params.init_xy_w, params.init_yaw))
    mujoco.mj_forward(model, data)
    policy = _policy(robot)
    params = jax.device_put(params)  # once, not at every step
    foot_ids = foot_geom_ids(robot, model)
    act = np.asarray(robot.actuator_index)
    trunk = model.body(robot.trunk_body).id
    f_min = robot.defaults.label_contact_min_n
    dt = np.float32(model.opt.timestep)
    bad_qacc = mujoco.mjtWarning.mjWARN_BADQACC
    ctrl_state = controller.init_state(jnp.asarray(robot.q_nominal, jnp.float32))
    contact = np.ones(4, bool)
    names = ("qpos", "qvel", "tau", "contact_force_n", "foot_vel_w", "foot_mu", "foot_pos_w", "ok")
    rec = {k: [] for k in names}
    for k in range(n_steps):
        ctrl_state, out = policy(
            params,
            ctrl_state,
            data.qpos.astype(np.float32),
            data.qvel.astype(np.float32),
            data.qfrc_bias.astype(np.float32),
            contact,
            np.float32(k) * dt,
        )
        out = np.asarray(out)
        tau, mu, vel_w, upright = out[:12], out[12:16], out[16:28].reshape(4, 3), out[28] > 0.5
        if set_foot_friction:
            model.geom_friction[foot_ids, 0] = mu
        data.ctrl[:] = 0.0
        data.ctrl[act] = tau
        data.xfrc_applied[:] = 0.0
        if push is not None and push[0] <= k < push[1]:
            data.xfrc_applied[trunk, :3] = push[2]
        rec["qpos"].append(data.qpos.copy())
        rec["qvel"].append(data.qvel.copy())
        rec["foot_pos_w"].append(data.geom_xpos[foot_ids].copy())
        if on_step is not None:
            on_step(k, data, mu)
        resets = data.warning[bad_qacc].number
        mujoco.mj_step(model, data)
        normal = foot_normal_forces(robot, model, data, foot_ids)
        contact = normal > f_min
        ok = bool(
            upright
            and data.warning[bad_qacc].number == resets  # no reset after a divergence
            and np.isfinite(out).all()
            and np.isfinite(normal).all()
            and np.isfinite(rec["qpos"][-1]).all()
            and np.isfinite(rec["qvel"][-1]).all()
        )
        rec["tau"].append(tau)
        rec["contact_force_n"].append(normal)
        rec["foot_vel_w"].append(vel_w)
        rec["foot_mu"].append(mu)
        rec["ok"].append(ok)
        if stop_when_fallen and not ok:
            break
    arrays = {k: np.asarray(v) for k, v in rec.items()}
    t_run = len(rec["ok"])
    contact_true, slip = labels.slip_labels(arrays["contact_force_n"], arrays["foot_vel_w"], f_min)
    arrays["contact_true"] = np.asarray(contact_true)
    arrays["slip_label"] = np.asarray(slip)
    arrays["valid"] = np.bool_(t_run == n_steps and arrays["ok"].all())
    return arrays


__all__ = [
    "closed_loop",
    "foot_geom_ids",
    "foot_normal_forces",
]
