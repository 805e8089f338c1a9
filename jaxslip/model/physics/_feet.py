"""Which geoms are a robot's feet and which its ground: what both backends' force readers need."""

import functools

import numpy as np


@functools.cache
def feet(robot) -> tuple[np.ndarray, np.ndarray, int]:
    """(foot geom ids (4,), geom id -> leg index or -1 (ngeom,), ground geom id)."""
    model = robot.mj_model()
    foot_geoms = np.array([model.geom(g).id for g in robot.foot_geoms])
    leg_of_geom = -np.ones(model.ngeom, np.int32)
    leg_of_geom[foot_geoms] = np.arange(len(foot_geoms))
    return foot_geoms, leg_of_geom, int(model.geom(robot.ground_geom).id)


__all__ = ["feet"]
