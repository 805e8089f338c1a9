"""The ``"mjx"`` backend: MJX's JAX implementation (the default).

Its contact list comes in a fixed order, one slot per foot-ground pair, and
its programs are deterministic where XLA's are (``--deterministic``).
"""

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from jaxslip.model._mjx import mjx
from jaxslip.model.physics._feet import feet

#: What ``mjx.Model.impl`` and ``mjx.Data.impl`` say of this backend.
IMPL = mjx.Impl.JAX


def missing() -> None:
    """Why this backend cannot run here: never (mujoco-mjx is a dependency)."""
    return None


def put_model(model: mujoco.MjModel, device) -> mjx.Model:
    """The MJX model of a C model on ``device``."""
    return mjx.put_model(model, device=device)


def data_sizes(robot, mx: mjx.Model, n_worlds: int) -> None:
    """None: MJX sizes its data itself (``physics.data_sizes``)."""
    return None


@functools.cache
def mjx_contact_slots(robot) -> np.ndarray:
    """(4,) each foot's contact slot in MJX's (JAX implementation) contact list.

    MJX's contact slots come in a fixed order; with only sphere-plane pairs
    there is one collision group and one slot per foot. tests/test_simulate.py
    checks this map against the geoms of the contacts after a real step.
    """
    from mujoco.mjx._src import collision_driver

    model = robot.mj_model()
    foot_geoms, _, ground = feet(robot)
    groups = collision_driver._geom_groups(model)
    geom_pairs = [pair[:2] for group in groups.values() for pair in group]
    slots = []
    for g in foot_geoms:
        hits = [i for i, pair in enumerate(geom_pairs) if set(pair) == {g, ground}]
        if len(hits) != 1:
            raise RuntimeError(f"expected one foot-ground contact slot for geom {g}: {hits}")
        slots.append(hits[0])
    return np.asarray(slots)


def foot_normal_forces(robot, data: mjx.Data) -> jax.Array:
    """(4,) each foot's normal force [N] (``physics.foot_normal_forces``; one world).

    A fixed contact slot per foot (``mjx_contact_slots``), its first
    constraint row (elliptic cones: the normal).
    """
    slots = mjx_contact_slots(robot)
    efc_adr = data._impl.contact.efc_address[slots]
    normal = jnp.where(efc_adr >= 0, data._impl.efc_force[efc_adr], 0.0)
    dist = data._impl.contact.dist[slots]
    return jnp.where(dist <= 0.0, normal, 0.0)


def compiler_options() -> dict:
    """No XLA options of its own."""
    return {}


def rollout_devices(devices):
    """``devices`` as given: MJX splits a batch over any number of devices."""
    return devices


__all__ = [
    "IMPL",
    "compiler_options",
    "data_sizes",
    "foot_normal_forces",
    "missing",
    "mjx_contact_slots",
    "put_model",
    "rollout_devices",
]
