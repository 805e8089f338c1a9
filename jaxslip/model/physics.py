"""The physics implementation under a rollout: MJX's JAX implementation or MuJoCo Warp.

A rollout (``jaxslip.model.simulate``) steps an ``mjx.Model``; which
implementation it is — ``"mjx"`` (MJX's JAX implementation, the default) or
``"warp"`` (MuJoCo Warp, which mujoco-mjx bundles and calls as
``impl="warp"``; it needs the ``warp-lang`` package, the extra
``pip install jaxslip[warp]``) — is a property of that model
(``implementation_of``), chosen once where the model is made
(``simulate.make_model(robot, physics=...)``). Everything above the physics
step (planner, controller, friction patches, labels, record) is the same code
for both.

What differs between the two lives here, one function each:

* ``put_model``: the MJX model of a C model;
* ``put_data``: one world's start data (Warp's sized by ``data_sizes`` for
  all the worlds a batch steps at once);
* ``foot_normal_forces``: each foot's normal force from the solver's result.

MuJoCo Warp keeps one contact list for all worlds of a batch, filled with
atomics (the order of the contacts may change from run to run), and one row
list per world; ``foot_normal_forces`` finds each foot's rows by the contact's
geoms, never by position. A Warp batch runs on one device
(``rollout_devices``).
"""

import functools
import importlib.util
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from jaxslip.errors import InputError
from jaxslip.model._mjx import mjx

IMPLEMENTATIONS = ("mjx", "warp")
DEFAULT = "mjx"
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


def warp_missing() -> str | None:
    """Why MuJoCo Warp cannot run in this process (None: it can)."""
    if importlib.util.find_spec("warp") is None:
        return f"the package {WARP_PACKAGE} is not installed"
    from mujoco.mjx import warp as mjx_warp

    if not mjx_warp.WARP_INSTALLED:
        return f"the package {WARP_PACKAGE} does not import"
    return None


def check(physics: str) -> str:
    """``physics`` if it names an implementation that can run here.

    Raises:
      InputError: an unknown name, or ``"warp"`` without ``warp-lang``
        (``--physics``; the command line exits 2 with this message).
    """
    if physics not in IMPLEMENTATIONS:
        raise InputError(
            "--physics", None, f"unknown physics {physics!r}; one of {list(IMPLEMENTATIONS)}"
        )
    if physics == "warp":
        why = warp_missing()
        if why is not None:
            raise InputError(
                "--physics",
                None,
                f"warp (MuJoCo Warp) needs {WARP_PACKAGE}: {why}; install it with "
                f"`{WARP_INSTALL}` (warp-lang==1.19.0 for mujoco 3.17)",
            )
    return physics


#: The XLA option that makes a GPU program's results depend only on its inputs (scatter-adds
#: and reductions in a fixed order, no autotuned nondeterministic kernels; jax#17844, and
#: jax#27796 for what it costs). XLA's CPU programs are deterministic without it.
DETERMINISTIC_XLA_FLAG = "--xla_gpu_deterministic_ops=true"


def set_deterministic(physics: str) -> None:
    """Makes this process's GPU programs deterministic, for ``--deterministic`` runs.

    Sets ``DETERMINISTIC_XLA_FLAG`` in ``XLA_FLAGS``, which XLA reads when JAX starts
    its backends: the command line calls this first thing.

    Raises:
      InputError: ``physics`` is ``"warp"`` (MuJoCo Warp has no deterministic mode: it
        gathers each step's contacts with atomics, in an order that changes from run to
        run), or JAX started its GPU backend before the flag was set.
    """
    if physics == "warp":
        raise InputError("--deterministic", None, "MuJoCo Warp has no deterministic mode (it "
                         "gathers contacts with atomics, in another order each run); use "
                         "--physics mjx")  # fmt: skip
    flags = os.environ.get("XLA_FLAGS", "")
    if DETERMINISTIC_XLA_FLAG in flags.split():
        return
    from jax._src import xla_bridge

    if xla_bridge.backends_are_initialized() and jax.default_backend() != "cpu":
        raise InputError("--deterministic", None, f"JAX started before {DETERMINISTIC_XLA_FLAG}"
                         " was set; set XLA_FLAGS before the process starts JAX")  # fmt: skip
    os.environ["XLA_FLAGS"] = f"{flags} {DETERMINISTIC_XLA_FLAG}".strip()


def deterministic() -> bool:
    """Whether this process runs its programs deterministically (``set_deterministic``)."""
    return DETERMINISTIC_XLA_FLAG in os.environ.get("XLA_FLAGS", "").split()


def implementation_of(x) -> str:
    """``"mjx"`` or ``"warp"``: the implementation of an ``mjx.Model`` or ``mjx.Data``."""
    return "warp" if x.impl == mjx.Impl.WARP else "mjx"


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


def put_model(model: mujoco.MjModel, physics: str = DEFAULT) -> mjx.Model:
    """The MJX model of a C model in one implementation.

    Warp: its in-kernel warning for a world whose solver or line search runs
    out of iterations is off (MJX's JAX implementation runs them out
    silently, and the robot's solver setting is chosen for that), the
    warnings of real overflows (contacts, constraint rows) stay on.
    """
    # this process's first device: MJX's default, jax.devices()[0], is process 0's
    # in a job of several processes (sharding.initialize); alone they are the same
    device = jax.local_devices()[0]
    if check(physics) == "mjx":
        return mjx.put_model(model, device=device)
    _configure_warp()
    from mujoco.mjx.third_party.mujoco_warp._src.types import OverflowType

    mx = mjx.put_model(model, impl="warp", device=device)
    warn = int(OverflowType.ALL & ~(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS))
    opt = mx.opt
    return mx.replace(opt=opt.replace(_impl=opt._impl.replace(warn_overflow=warn)))


def data_sizes(robot, mx: mjx.Model, n_worlds: int) -> tuple[int, int] | None:
    """Warp: (naconmax, njmax) of a batch of ``n_worlds`` worlds of ``mx``; MJX: None.

    naconmax: Warp's contact list, shared by all worlds one step call advances,
    holds one contact per foot sphere and world (a robot's MJCF collides only
    its foot spheres with the ground plane, SPEC §13). njmax: the most
    constraint rows one world can have (contacts by cone and condim, limited
    joints and tendons, equalities, dofs with friction loss), plus
    ``WARP_ROW_SLACK``. Read from ``mx``'s static fields (usable under
    ``jit``); friction loss from the robot's C model.
    """
    if implementation_of(mx) == "mjx":
        return None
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


def put_data(
    model: mujoco.MjModel, data: mujoco.MjData, sizes: tuple[int, int] | None = None
) -> mjx.Data:
    """One world's MJX data of a C state; ``sizes`` from ``data_sizes`` (None: MJX).

    Warp: broadcast the result over the batch with ``vmap`` (its contact
    fields stay unbatched, one list for all worlds), never with ``tree.map``.
    """
    device = jax.local_devices()[0]  # as in put_model
    if sizes is None:
        return mjx.put_data(model, data, device=device)
    naconmax, njmax = sizes
    return mjx.put_data(model, data, impl="warp", naconmax=naconmax, njmax=njmax, device=device)


@functools.cache
def _feet(robot) -> tuple[np.ndarray, np.ndarray, int]:
    """(foot geom ids (4,), geom id -> leg index or -1 (ngeom,), ground geom id)."""
    model = robot.mj_model()
    foot_geoms = np.array([model.geom(g).id for g in robot.foot_geoms])
    leg_of_geom = -np.ones(model.ngeom, np.int32)
    leg_of_geom[foot_geoms] = np.arange(len(foot_geoms))
    return foot_geoms, leg_of_geom, int(model.geom(robot.ground_geom).id)


@functools.cache
def mjx_contact_slots(robot) -> np.ndarray:
    """(4,) each foot's contact slot in MJX's (JAX implementation) contact list.

    MJX's contact slots come in a fixed order; with only sphere-plane pairs
    there is one collision group and one slot per foot. tests/test_simulate.py
    checks this map against the geoms of the contacts after a real step.
    """
    from mujoco.mjx._src import collision_driver

    model = robot.mj_model()
    foot_geoms, _, ground = _feet(robot)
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
    """(4,) each foot's normal force [N] of the solve that produced ``data`` (one world).

    A foot's force counts only for a penetrating contact (``dist <= 0``); a
    contact inside the margin but not touching gives 0. Call inside ``vmap``
    (one world's view of the data).

    MJX: a fixed contact slot per foot (``mjx_contact_slots``), its first
    constraint row (elliptic cones: the normal). Warp: the contacts of all
    worlds are one list in no fixed order; each constraint row of this world
    names its contact (``efc__id``), and a foot's normal force is its
    contact's first row (elliptic) or the sum of its rows (pyramidal, as
    ``mj_contactForce``), rows past ``nefc`` left out; the foot is found from
    the contact's geoms.
    """
    if implementation_of(data) == "mjx":
        slots = mjx_contact_slots(robot)
        efc_adr = data._impl.contact.efc_address[slots]
        normal = jnp.where(efc_adr >= 0, data._impl.efc_force[efc_adr], 0.0)
        dist = data._impl.contact.dist[slots]
        return jnp.where(dist <= 0.0, normal, 0.0)
    _, leg_of_geom, ground = _feet(robot)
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


def compiler_options(mx: mjx.Model) -> dict:
    """XLA options for a jitted program that steps ``mx`` here (Warp on a GPU: graphs)."""
    if implementation_of(mx) == "warp" and jax.default_backend() == "gpu":
        return dict(WARP_GPU_COMPILER_OPTIONS)
    return {}


def rollout_devices(physics: str, devices=None):
    """The device selection (``sharding.Devices``) a rollout batch of ``physics`` runs on.

    MJX: ``devices`` as given. Warp: one device (its contact list is one array
    for the whole batch, which a split over devices would cut): None becomes
    1, a selection of several is refused.

    Raises:
      InputError: Warp on more than one device (``--devices``).
    """
    if physics != "warp":
        return devices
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
    "DEFAULT",
    "IMPLEMENTATIONS",
    "WARP_INSTALL",
    "WARP_PACKAGE",
    "check",
    "compiler_options",
    "data_sizes",
    "foot_normal_forces",
    "implementation_of",
    "mjx_contact_slots",
    "put_data",
    "put_model",
    "rollout_devices",
    "warp_missing",
]
