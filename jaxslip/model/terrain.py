"""Ground with low-friction patches ("ice"), and the friction a foot feels.

The ground is one plane. Ice patches are axis-aligned rectangles in W with
their own friction coefficient. Instead of colliding with tiled boxes (which
costs MJX a collision test for every foot-tile pair at every step), the
simulator keeps the plane and, at each step, sets each foot geom's friction to
the friction of the ground under that foot: foot geoms have a higher contact
priority than the ground, so MuJoCo uses the foot's friction unmixed. Tests
check that this gives the same contact forces as a C MuJoCo model with real
tiled patches.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

MAX_PATCHES = 4


class Terrain(NamedTuple):
    """Friction map of one rollout.

    Attributes:
      ground_mu: () friction coefficient outside the patches.
      patch_lo_w: (K, 2) lower xy corner of each patch in W [m].
      patch_hi_w: (K, 2) upper xy corner of each patch in W [m].
      patch_mu: (K,) friction coefficient on each patch.
      patch_active: (K,) bool, whether the patch exists.
    """

    ground_mu: jax.Array
    patch_lo_w: jax.Array
    patch_hi_w: jax.Array
    patch_mu: jax.Array
    patch_active: jax.Array


def uniform(mu: float, max_patches: int = MAX_PATCHES) -> Terrain:
    """Terrain without patches, friction ``mu`` everywhere."""
    zeros = jnp.zeros((max_patches, 2), jnp.float32)
    return Terrain(
        ground_mu=jnp.float32(mu),
        patch_lo_w=zeros,
        patch_hi_w=zeros,
        patch_mu=jnp.ones(max_patches, jnp.float32),
        patch_active=jnp.zeros(max_patches, bool),
    )


def with_patches(ground_mu: float, patches: list[tuple], max_patches: int = MAX_PATCHES) -> Terrain:
    """Terrain from a list of ``((x_lo, y_lo), (x_hi, y_hi), mu)`` patches in W [m]."""
    if len(patches) > max_patches:
        raise ValueError(f"{len(patches)} patches given, at most {max_patches} supported")
    terrain = uniform(ground_mu, max_patches)
    n = len(patches)
    if n == 0:
        return terrain
    lo = jnp.asarray([p[0] for p in patches], jnp.float32)
    hi = jnp.asarray([p[1] for p in patches], jnp.float32)
    mu = jnp.asarray([p[2] for p in patches], jnp.float32)
    return terrain._replace(
        patch_lo_w=terrain.patch_lo_w.at[:n].set(lo),
        patch_hi_w=terrain.patch_hi_w.at[:n].set(hi),
        patch_mu=terrain.patch_mu.at[:n].set(mu),
        patch_active=terrain.patch_active.at[:n].set(True),
    )


def friction_at(terrain: Terrain, xy_w: jax.Array) -> jax.Array:
    """Friction coefficient of the ground at points ``xy_w`` (..., 2) in W.

    Where patches overlap, the lowest friction wins.
    """
    xy = xy_w[..., None, :]  # (..., 1, 2)
    inside = (
        jnp.all((xy >= terrain.patch_lo_w) & (xy <= terrain.patch_hi_w), axis=-1)
        & terrain.patch_active
    )  # (..., K)
    mu_patch = jnp.where(inside, terrain.patch_mu, jnp.inf).min(axis=-1)
    return jnp.minimum(mu_patch, terrain.ground_mu)


def on_patch(terrain: Terrain, xy_w: jax.Array) -> jax.Array:
    """Whether points ``xy_w`` (..., 2) lie on an active patch (bool (...))."""
    xy = xy_w[..., None, :]
    inside = jnp.all((xy >= terrain.patch_lo_w) & (xy <= terrain.patch_hi_w), axis=-1)
    return jnp.any(inside & terrain.patch_active, axis=-1)
