"""C MuJoCo counterparts of the MJX rollout, used as oracles by the tests.

``closed_loop`` runs the same planner and controller (the jitted JAX
functions) against C MuJoCo in a Python loop, with each foot's friction set
from the patch map exactly as ``simulate.step`` does, and records the same
ground-truth quantities from ``mj_contactForce``.
"""

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from jaxslip import robots
from jaxslip.model import controller, gait, kinematics, labels, simulate, terrain

HYQ = robots.load("hyq")


def unbatch(tree, i=0):
    return jax.tree.map(lambda x: x[i], tree)


@functools.cache
def _jitted_policy():
    @jax.jit
    def policy(params, ctrl_state, qpos, qvel, bias, contact, t):
        truth = controller.RobotState(
            qpos[:3], qpos[3:7], qvel[:3], qvel[3:6], qpos[7:], qvel[6:], bias[6:], contact
        )
        ref = gait.gait_reference(HYQ, params.gait, t)
        ctrl_state, cmd = controller.control(
            HYQ, params.ctrl, ctrl_state, truth, ref, params.gait.base_height_m
        )
        rot = controller.quat_to_mat(truth.base_quat_w)
        feet_w = truth.base_pos_w + kinematics.foot_positions(HYQ, truth.q) @ rot.T
        mu = terrain.friction_at(params.terrain, feet_w[:, :2])
        vel_w = labels.contact_point_velocities_w(
            HYQ, truth.base_quat_w, truth.base_vel_w, truth.base_angvel_b, truth.q, truth.qd
        )
        return ctrl_state, cmd.tau, mu, vel_w

    return policy


def foot_normal_forces(model, data):
    """(4,) normal force of each foot's contacts with anything, from mj_contactForce."""
    foot_ids = [model.geom(g).id for g in HYQ.foot_geoms]
    out = np.zeros(4)
    force = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        for leg, g in enumerate(foot_ids):
            if g in (c.geom1, c.geom2) and c.dist <= 0:
                mujoco.mj_contactForce(model, data, i, force)
                out[leg] += force[0]
    return out


def closed_loop(params, n_steps, model=None, set_foot_friction=True, push=None, on_step=None):
    """One rollout in C MuJoCo with the JAX planner/controller in the loop.

    Args:
      params: unbatched RolloutParams.
      n_steps: steps to run.
      model: C model (default: the shipped HyQ).
      set_foot_friction: set foot geom friction from the patch map each step
        (the simulator's mechanism); False for models with real tiled patches.
      push: optional (start_step, stop_step, force_w (3,)) applied to the trunk.
      on_step: optional ``on_step(k, data, mu)``, called with the step's inputs set,
        just before ``mj_step``.

    Returns:
      dict of per-step arrays: qpos, tau, contact_force_n, foot_vel_w, foot_mu,
      foot_pos_w (foot sphere centres before the step).
    """
    model = HYQ.mj_model() if model is None else model
    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(simulate.initial_qpos(HYQ, params.init_xy_w, params.init_yaw))
    mujoco.mj_forward(model, data)
    policy = _jitted_policy()
    foot_ids = [model.geom(g).id for g in HYQ.foot_geoms]
    trunk = model.body("trunk").id
    ctrl_state = controller.init_state(jnp.asarray(HYQ.q_nominal, jnp.float32))
    contact = np.ones(4, bool)
    names = ("qpos", "tau", "contact_force_n", "foot_vel_w", "foot_mu", "foot_pos_w")
    rec = {k: [] for k in names}
    for k in range(n_steps):
        ctrl_state, tau, mu, vel_w = policy(
            params,
            ctrl_state,
            data.qpos.astype(np.float32),
            data.qvel.astype(np.float32),
            data.qfrc_bias.astype(np.float32),
            jnp.asarray(contact),
            np.float32(k * model.opt.timestep),
        )
        mu = np.asarray(mu)
        if set_foot_friction:
            model.geom_friction[foot_ids, 0] = mu
        data.ctrl[:] = np.asarray(tau)
        data.xfrc_applied[:] = 0.0
        if push is not None and push[0] <= k < push[1]:
            data.xfrc_applied[trunk, :3] = push[2]
        rec["qpos"].append(data.qpos.copy())
        rec["foot_pos_w"].append(data.geom_xpos[foot_ids].copy())
        if on_step is not None:
            on_step(k, data, mu)
        mujoco.mj_step(model, data)
        normal = foot_normal_forces(model, data)
        contact = normal > HYQ.defaults.label_contact_min_n
        rec["tau"].append(np.asarray(tau))
        rec["contact_force_n"].append(normal)
        rec["foot_vel_w"].append(np.asarray(vel_w))
        rec["foot_mu"].append(mu)
    return {k: np.asarray(v) for k, v in rec.items()}


def tiled_model(ground_mu, ice_tiles, extent=4.0, tile=0.25):
    """HyQ on a ground tiled with flush boxes; ``ice_tiles`` (list of (i, j)) get mu 0.08.

    Tiles are ``tile`` m squares centred on a grid from -extent to extent; the
    foot geoms get friction 0.01 so MuJoCo's max-mixing picks the tile's.
    """
    spec = mujoco.MjSpec.from_string(HYQ.mjcf)
    ground = spec.geom("ground")
    ground.delete() if hasattr(ground, "delete") else spec.delete(ground)
    for leg in HYQ.foot_geoms:
        g = spec.geom(leg)
        g.priority = 0
        g.friction = [0.01, 0.005, 0.0001]
    n = int(round(2 * extent / tile))
    world = spec.worldbody
    for i in range(n):
        for j in range(n):
            ice = (i, j) in ice_tiles
            world.add_geom(
                name=f"tile_{i}_{j}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[tile / 2, tile / 2, 0.05],
                pos=[-extent + (i + 0.5) * tile, -extent + (j + 0.5) * tile, -0.05],
                friction=[0.08 if ice else ground_mu, 0.005, 0.0001],
                contype=0,
                conaffinity=1,
                condim=3,
            )
    return spec.compile()


def tile_index(x, y, extent=4.0, tile=0.25):
    return int((x + extent) // tile), int((y + extent) // tile)
