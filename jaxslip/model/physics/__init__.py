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

What differs between the two is one ``Backend`` each (``BACKENDS``; the
modules ``mjx`` and ``warp``, which import without warp-lang), behind one
function each here:

* ``put_model``: the MJX model of a C model;
* ``put_data``: one world's start data (Warp's sized by ``data_sizes`` for
  all the worlds a batch steps at once);
* ``foot_normal_forces``: each foot's normal force from the solver's result;
* ``compiler_options``, ``rollout_devices``, ``check`` and
  ``set_deterministic``: what a program, a device selection, this process and
  ``--deterministic`` must be for it.
"""

import dataclasses
import os
from collections.abc import Callable

import jax
import mujoco

from jaxslip.errors import InputError
from jaxslip.model._mjx import mjx as _mujoco_mjx
from jaxslip.model.physics import mjx, warp
from jaxslip.model.physics.mjx import mjx_contact_slots
from jaxslip.model.physics.warp import (
    WARP_CACHE_SUBDIR,
    WARP_GPU_COMPILER_OPTIONS,
    WARP_INSTALL,
    WARP_PACKAGE,
    WARP_ROW_SLACK,
)
from jaxslip.model.physics.warp import missing as warp_missing


@dataclasses.dataclass(frozen=True)
class Backend:
    """One physics implementation: what the functions of this package do for it.

    Attributes:
      name: its ``--physics`` name.
      impl: the ``mjx.Impl`` its models and data carry (``implementation_of``).
      missing: why it cannot run in this process (None: it can).
      requirement: what ``check`` says it needs where ``missing`` finds a reason.
      install_hint: how to get that.
      nondeterministic: why ``--deterministic`` refuses it (None: it does not).
      put_model: (C model, device) -> its MJX model.
      data_sizes: (robot, model, worlds) -> ``put_data``'s sizes (None: MJX's own).
      foot_normal_forces: (robot, one world's data) -> (4,) normal forces [N].
      compiler_options: () -> XLA options for a jitted program that steps it here.
      rollout_devices: (device selection) -> the one a rollout batch runs on.
      one_device: a batch runs on one device only (it cannot be split over several).
    """

    name: str
    impl: _mujoco_mjx.Impl
    missing: Callable[[], str | None]
    requirement: str | None
    install_hint: str | None
    nondeterministic: str | None
    put_model: Callable
    data_sizes: Callable
    foot_normal_forces: Callable
    compiler_options: Callable[[], dict]
    rollout_devices: Callable
    one_device: bool


#: The backends by ``--physics`` name; the command line's choices.
BACKENDS: dict[str, Backend] = {
    b.name: b
    for b in (
        Backend(
            name="mjx",
            impl=mjx.IMPL,
            missing=mjx.missing,
            requirement=None,
            install_hint=None,
            nondeterministic=None,
            put_model=mjx.put_model,
            data_sizes=mjx.data_sizes,
            foot_normal_forces=mjx.foot_normal_forces,
            compiler_options=mjx.compiler_options,
            rollout_devices=mjx.rollout_devices,
            one_device=False,
        ),
        Backend(
            name="warp",
            impl=warp.IMPL,
            # looked up when called, so that a test can stand in for warp_missing
            missing=lambda: warp_missing(),
            requirement=warp.REQUIREMENT,
            install_hint=warp.INSTALL_HINT,
            nondeterministic=warp.NONDETERMINISTIC,
            put_model=warp.put_model,
            data_sizes=warp.data_sizes,
            foot_normal_forces=warp.foot_normal_forces,
            compiler_options=warp.compiler_options,
            rollout_devices=warp.rollout_devices,
            one_device=True,
        ),
    )
}
IMPLEMENTATIONS = tuple(BACKENDS)
DEFAULT = "mjx"


def _backend(physics: str) -> Backend:
    """The backend called ``physics``; an unknown name: the default's (``check`` refuses it)."""
    return BACKENDS.get(physics, BACKENDS[DEFAULT])


def check(physics: str) -> str:
    """``physics`` if it names an implementation that can run here.

    Raises:
      InputError: an unknown name, or ``"warp"`` without ``warp-lang``
        (``--physics``; the command line exits 2 with this message).
    """
    if physics not in BACKENDS:
        raise InputError(
            "--physics", None, f"unknown physics {physics!r}; one of {list(IMPLEMENTATIONS)}"
        )
    backend = BACKENDS[physics]
    why = backend.missing()
    if why is not None:
        raise InputError(
            "--physics",
            None,
            f"{backend.requirement}: {why}; install it with {backend.install_hint}",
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
    refusal = _backend(physics).nondeterministic
    if refusal is not None:
        raise InputError("--deterministic", None, refusal)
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
    return next((b.name for b in BACKENDS.values() if x.impl == b.impl), DEFAULT)


def put_model(model: mujoco.MjModel, physics: str = DEFAULT) -> _mujoco_mjx.Model:
    """The MJX model of a C model in one implementation (its backend's ``put_model``)."""
    # this process's first device: MJX's default, jax.devices()[0], is process 0's
    # in a job of several processes (sharding.initialize); alone they are the same
    device = jax.local_devices()[0]
    return BACKENDS[check(physics)].put_model(model, device)


def data_sizes(robot, mx: _mujoco_mjx.Model, n_worlds: int) -> tuple[int, int] | None:
    """Warp: (naconmax, njmax) of a batch of ``n_worlds`` worlds of ``mx``; MJX: None.

    ``warp.data_sizes`` says how they are counted.
    """
    return BACKENDS[implementation_of(mx)].data_sizes(robot, mx, n_worlds)


def put_data(
    model: mujoco.MjModel, data: mujoco.MjData, sizes: tuple[int, int] | None = None
) -> _mujoco_mjx.Data:
    """One world's MJX data of a C state; ``sizes`` from ``data_sizes`` (None: MJX).

    Warp: broadcast the result over the batch with ``vmap`` (its contact
    fields stay unbatched, one list for all worlds), never with ``tree.map``.
    """
    device = jax.local_devices()[0]  # as in put_model
    if sizes is None:
        return _mujoco_mjx.put_data(model, data, device=device)
    naconmax, njmax = sizes
    return _mujoco_mjx.put_data(
        model, data, impl="warp", naconmax=naconmax, njmax=njmax, device=device
    )


def foot_normal_forces(robot, data: _mujoco_mjx.Data) -> jax.Array:
    """(4,) each foot's normal force [N] of the solve that produced ``data`` (one world).

    A foot's force counts only for a penetrating contact (``dist <= 0``); a
    contact inside the margin but not touching gives 0. Call inside ``vmap``
    (one world's view of the data). How each backend finds a foot's rows:
    ``mjx.foot_normal_forces``, ``warp.foot_normal_forces``.
    """
    return BACKENDS[implementation_of(data)].foot_normal_forces(robot, data)


def compiler_options(mx: _mujoco_mjx.Model) -> dict:
    """XLA options for a jitted program that steps ``mx`` here (Warp on a GPU: graphs)."""
    return BACKENDS[implementation_of(mx)].compiler_options()


def rollout_devices(physics: str, devices=None):
    """The device selection (``sharding.Devices``) a rollout batch of ``physics`` runs on.

    MJX: ``devices`` as given. Warp: one device (its contact list is one array
    for the whole batch, which a split over devices would cut): None becomes
    1, a selection of several is refused.

    Raises:
      InputError: Warp on more than one device (``--devices``).
    """
    return _backend(physics).rollout_devices(devices)


def feeding_devices(physics: str, devices=None):
    """The devices of a simulation that feeds a job on ``devices`` (``tune --simulate``).

    A backend that splits a batch over devices (MJX) simulates on the job's; one
    that cannot (Warp) on one, and ``devices`` are then the job's alone.
    """
    return 1 if _backend(physics).one_device else devices


__all__ = [
    "BACKENDS",
    "DEFAULT",
    "DETERMINISTIC_XLA_FLAG",
    "IMPLEMENTATIONS",
    "feeding_devices",
    "WARP_CACHE_SUBDIR",
    "WARP_GPU_COMPILER_OPTIONS",
    "WARP_INSTALL",
    "WARP_PACKAGE",
    "WARP_ROW_SLACK",
    "Backend",
    "check",
    "compiler_options",
    "data_sizes",
    "deterministic",
    "foot_normal_forces",
    "implementation_of",
    "mjx_contact_slots",
    "put_data",
    "put_model",
    "rollout_devices",
    "set_deterministic",
    "warp_missing",
]
