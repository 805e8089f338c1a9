"""C MuJoCo counterparts of the MJX rollout, used as oracles by the tests (HyQ).

``closed_loop`` is ``jaxslip.model.csim.closed_loop`` for HyQ: the same
planner and controller (the jitted JAX functions) against C MuJoCo in a
Python loop, with each foot's friction set from the patch map exactly as
``simulate.step`` does, and the same ground-truth quantities from
``mj_contactForce``. ``tiled_model`` is a HyQ whose ground is real tiles.
"""

import jax
import jax.numpy as jnp
import mujoco

from jaxslip import robots
from jaxslip.model import csim

HYQ = robots.load("hyq")


def unbatch(tree, i=0):
    return jax.tree.map(lambda x: x[i], tree)


def foot_normal_forces(model, data):
    """(4,) normal force of each foot's contacts with anything, from mj_contactForce."""
    return csim.foot_normal_forces(HYQ, model, data)


def closed_loop(params, n_steps, model=None, set_foot_friction=True, push=None, on_step=None):
    """One rollout of HyQ in C MuJoCo with the JAX planner/controller in the loop.

    ``csim.closed_loop(HYQ, ...)``: its dict of per-step arrays (qpos, tau,
    contact_force_n, foot_vel_w, foot_mu, foot_pos_w, the labels, ...).
    """
    return csim.closed_loop(
        HYQ, params, n_steps, model, set_foot_friction=set_foot_friction, push=push,
        on_step=on_step,
    )  # fmt: skip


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


def limp(params):
    """``params`` with a controller that holds nothing up (no joint stiffness, no trunk
    control): the robot collapses (a rollout to mark invalid)."""
    ctrl = params.ctrl
    return params._replace(
        ctrl=ctrl._replace(
            kp_joint=jnp.float32(0.0),
            kd_joint=jnp.float32(0.5),
            kp_joint_stance=jnp.float32(0.0),
            kd_joint_stance=jnp.float32(0.5),
            mass_kg=jnp.float32(0.0),
            kp_height=jnp.float32(0.0),
            kd_height=jnp.float32(0.0),
            kp_attitude=jnp.float32(0.0),
            kd_angvel=jnp.float32(0.0),
        )
    )
