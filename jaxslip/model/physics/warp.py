"""The ``"warp"`` backend: MuJoCo Warp, which mujoco-mjx bundles and calls as ``impl="warp"``.

It needs the ``warp-lang`` package (the extra ``pip install jaxslip[warp]``);
this module imports without it (``missing`` says why the backend cannot run).

MuJoCo Warp keeps one contact list for all worlds of a batch, filled with
atomics (the order of the contacts may change from run to run), and one row
list per world; ``foot_normal_forces`` finds each foot's rows by the contact's
geoms, never by position. A Warp batch runs on one device
(``rollout_devices``), and has no deterministic mode.
"""

import importlib.util
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from jaxslip.errors import InputError
from jaxslip.model._mjx import mjx
from jaxslip.model.physics._feet import feet

#: What ``mjx.Model.impl`` and ``mjx.Data.impl`` say of this backend.
IMPL = mjx.Impl.WARP
#: The package MuJoCo Warp needs, and how to get it.
WARP_PACKAGE = "warp-lang"
WARP_INSTALL = "pip install jaxslip[warp]"
#: Warp's kernel cache, as a sub-folder of jaxslip's compile cache
#: (``jaxslip.compile_cache``): a fresh machine compiles Warp's kernels once
#: (about 44 s on an H100, 84 s on a CPU), later processes load them.
WARP_CACHE_SUBDIR = "warp"
#: Constraint rows per world beyond the most the model can have (``njmax``).
WARP_ROW_SLACK = 4
#: XLA options for a jitted program that steps MuJoCo Warp on a GPU (MJX's own
#: Warp benchmark, ``mujoco/mjx/warp/testspeed.py``, compiles with them).
WARP_GPU_COMPILER_OPTIONS = {"xla_gpu_graph_min_graph_size": 1}
#: What ``physics.check`` says where ``missing`` finds a reason.
REQUIREMENT = f"warp (MuJoCo Warp) needs {WARP_PACKAGE}"
INSTALL_HINT = f"`{WARP_INSTALL}` (warp-lang==1.19.0 for mujoco 3.17)"
#: Why ``--deterministic`` refuses it.
NONDETERMINISTIC = ("MuJoCo Warp has no deterministic mode (it gathers contacts with atomics, "
                    "in another order each run); use --physics mjx")  # fmt: skip


def missing() -> str | None:
    """Why MuJoCo Warp cannot run in this process (None: it can)."""
    if importlib.util.find_spec("warp") is None:
        return f"the package {WARP_PACKAGE} is not installed"
    from mujoco.mjx import warp as mjx_warp

    if not mjx_warp.WARP_INSTALLED:
        return f"the package {WARP_PACKAGE} does not import"
    return None


def _configure_warp() -> None:
    """Warp's kernel cache in jaxslip's compile cache folder; Warp's info messages off.

    ``WARP_CACHE_PATH``, when set, wins; the cache folder is only set before
    Warp initialises (once per process).
    """
    import warp as wp

    from jaxslip import compile_cache

    wp.config.log_level = wp.LOG_WARNING  # no banner, no line per module load
    folder = compile_cache.cache_dir()
    if folder is not None and "WARP_CACHE_PATH" not in os.environ:
        if wp.config.kernel_cache_dir is None:
            wp.config.kernel_cache_dir = os.fspath(folder / WARP_CACHE_SUBDIR)


def put_model(model: mujoco.MjModel, device) -> mjx.Model:
    """The MuJoCo Warp model of a C model on ``device``.

    Its in-kernel warning for a world whose solver or line search runs
    out of iterations is off (MJX's JAX implementation runs them out
    silently, and the robot's solver setting is chosen for that), the
    warnings of real overflows (contacts, constraint rows) stay on.
    """
    _configure_warp()
    from mujoco.mjx.third_party.mujoco_warp._src.types import OverflowType

    mx = mjx.put_model(model, impl="warp", device=device)
    warn = int(OverflowType.ALL & ~(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS))
    opt = mx.opt
    return mx.replace(opt=opt.replace(_impl=opt._impl.replace(warn_overflow=warn)))


def data_sizes(robot, mx: mjx.Model, n_worlds: int) -> tuple[int, int]:
    """(naconmax, njmax) of a batch of ``n_worlds`` worlds of ``mx``.

    naconmax: Warp's contact list, shared by all worlds one step call advances,
    holds one contact per foot sphere and world (a robot's MJCF collides only
    its foot spheres with the ground plane, SPEC §13). njmax: the most
    constraint rows one world can have (contacts by cone and condim, limited
    joints and tendons, equalities, dofs with friction loss), plus
    ``WARP_ROW_SLACK``. Read from ``mx``'s static fields (usable under
    ``jit``); friction loss from the robot's C model.
    """
    ncon = len(robot.foot_geoms)
    condim = int(np.max(mx.geom_condim))
    if int(mx.opt.cone) == int(mujoco.mjtCone.mjCONE_PYRAMIDAL):
        per_contact = max(1, 2 * (condim - 1))
    else:
        per_contact = condim
    limits = int(np.sum(mx.jnt_limited)) + int(np.sum(mx.tendon_limited))
    friction = int(np.count_nonzero(robot.mj_model().dof_frictionloss > 0))
    njmax = ncon * per_contact + limits + 6 * int(mx.neq) + friction + WARP_ROW_SLACK
    return ncon * int(n_worlds), njmax


def foot_normal_forces(robot, data: mjx.Data) -> jax.Array:
    """(4,) each foot's normal force [N] (``physics.foot_normal_forces``; one world).

    The contacts of all worlds are one list in no fixed order; each
    constraint row of this world names its contact (``efc__id``), and a
    foot's normal force is its contact's first row (elliptic) or the sum of
    its rows (pyramidal, as ``mj_contactForce``), rows past ``nefc`` left
    out; the foot is found from the contact's geoms.
    """
    _, leg_of_geom, ground = feet(robot)
    im = data._impl
    rows = jnp.arange(im.efc__force.shape[-1])
    elliptic = im.efc__type == int(mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC)
    pyramidal = im.efc__type == int(mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL)
    c = jnp.where(elliptic | pyramidal, im.efc__id, 0)  # the row's contact
    first = im.contact__efc_address[c, 0] == rows
    geom = im.contact__geom[c]
    on_ground = (geom[:, 0] == ground) | (geom[:, 1] == ground)
    leg = jnp.asarray(leg_of_geom)[jnp.where(geom[:, 0] == ground, geom[:, 1], geom[:, 0])]
    use = (
        (pyramidal | (elliptic & first))
        & (rows < im.nefc)
        & (im.contact__dist[c] <= 0.0)
        & on_ground
    )
    hit = (leg[:, None] == jnp.arange(4)[None]) & use[:, None]
    return jnp.sum(jnp.where(hit, im.efc__force[:, None], 0.0), axis=0)


def compiler_options() -> dict:
    """XLA options for a jitted program that steps Warp here (on a GPU: graphs)."""
    if jax.default_backend() == "gpu":
        return dict(WARP_GPU_COMPILER_OPTIONS)
    return {}


def rollout_devices(devices):
    """One device for a batch: None becomes 1, a selection of several is refused.

    Warp's contact list is one array for the whole batch, which a split over
    devices would cut.

    Raises:
      InputError: more than one device (``--devices``).
    """
    if devices is None:
        return 1
    if isinstance(devices, jax.sharding.Mesh):
        count = int(devices.devices.size)
    elif isinstance(devices, int | np.integer):
        count = int(devices)
    else:
        count = len(devices)
    if count > 1:
        raise InputError(
            "--devices",
            None,
            f"--physics warp runs a batch on one device, not {count}; pass --devices 1",
        )
    return devices


__all__ = [
    "IMPL",
    "INSTALL_HINT",
    "NONDETERMINISTIC",
    "REQUIREMENT",
    "WARP_CACHE_SUBDIR",
    "WARP_GPU_COMPILER_OPTIONS",
    "WARP_INSTALL",
    "WARP_PACKAGE",
    "WARP_ROW_SLACK",
    "compiler_options",
    "data_sizes",
    "foot_normal_forces",
    "missing",
    "put_model",
    "rollout_devices",
]
