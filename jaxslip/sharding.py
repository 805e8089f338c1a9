"""Spreading rollouts over the local devices: a 1-D ``Mesh`` on the rollout axis.

Simulation, tuning and sweeps are data parallel over rollouts: every rollout
is independent (simulation), or enters only through sums and pooled
percentiles (tuning loss, metrics). So one mechanism serves all three: a 1-D
``jax.sharding.Mesh`` over the chosen local devices with the axis name
``AXIS``, and arrays whose leading (rollout) axis is split over it with
``NamedSharding(mesh, PartitionSpec(AXIS))``. ``jit`` then partitions the
computation (GSPMD); nothing else changes in the code that runs on the arrays.

Placing an array with ``device_put`` needs the rollout count to be a multiple
of the device count; ``pad_rollouts`` repeats rows to get there (callers drop
the padding, or make the padded rows neutral, and say which). Inside ``jit``
``constrain_rollouts`` accepts any count (XLA pads internally).

With one device the mesh has one device and the compiled programs are the
unsharded ones.

Several processes (one job over several hosts, or several processes on one
machine): ``initialize`` is the one place that calls
``jax.distributed.initialize``. Simulation splits one seed's chunks over the
processes (``owned``: chunk c belongs to process c mod P), each on its own
local mesh (``rollout_mesh``); tuning and sweeps run on ``job_mesh``, the same
1-D mesh over the devices of every process, so ``jit`` partitions them over
all of them. With one process ``job_mesh`` is ``rollout_mesh`` and nothing
changes. Only the lead process (``is_lead``, process 0) writes a job's single
outputs (manifest, config, report, sweep results).
"""

import math
import os
import re
from collections.abc import Mapping, Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxslip.errors import InputError

AXIS = "rollouts"

Devices = int | Sequence[jax.Device] | Mesh | None
"""A device selection: a count (the first N local devices), devices, a mesh, or None (all)."""


COORDINATOR_RE = re.compile(r"^(?P<host>[^:\s]+|\[[0-9a-fA-F:]+\]):(?P<port>[0-9]{1,5})$")


def cluster_size(env: Mapping[str, str] | None = None) -> int:
    """Processes a launcher started for this job, as ``jax.distributed`` detects it (else 1).

    Recognised: a SLURM step (``srun``: ``SLURM_STEP_NODELIST`` and
    ``SLURM_NTASKS``, with the other variables JAX reads) and Open MPI
    (``mpirun``: ``OMPI_MCA_orte_hnp_uri``, ``OMPI_COMM_WORLD_SIZE``). An
    ``sbatch`` script outside ``srun``, or a one-task step, is one process.

    Args:
      env: environment mapping (default: ``os.environ``).
    """
    env = os.environ if env is None else env
    slurm = ("SLURM_JOB_ID", "SLURM_STEP_NODELIST", "SLURM_NTASKS", "SLURM_PROCID",
             "SLURM_LOCALID")  # fmt: skip
    try:
        if all(k in env for k in slurm):
            return max(1, int(env["SLURM_NTASKS"]))
        if "OMPI_MCA_orte_hnp_uri" in env and "OMPI_COMM_WORLD_SIZE" in env:
            return max(1, int(env["OMPI_COMM_WORLD_SIZE"]))
    except ValueError:
        return 1
    return 1


def check_processes(
    coordinator: str | None, num_processes: int | None, process_id: int | None
) -> bool:
    """Checks the three settings of a job of several processes; True if they ask for one.

    None of them: False (one process, or whatever ``cluster_size`` detects).
    Otherwise all three are needed, the coordinator as HOST:PORT, and
    0 ≤ process_id < num_processes. ``num_processes`` 1 is one process (False).

    Raises:
      InputError: a missing or out-of-range setting (naming its option).
    """
    given = {"--coordinator": coordinator, "--num-processes": num_processes,
             "--process-id": process_id}  # fmt: skip
    if all(v is None for v in given.values()):
        return False
    missing = [k for k, v in given.items() if v is None]
    if missing:
        others = ", ".join(k for k in given if k != missing[0])
        how = "every process of a job gets --coordinator HOST:PORT --num-processes N --process-id K"
        raise InputError(missing[0], None, f"is needed with {others} ({how})")
    m = COORDINATOR_RE.match(str(coordinator))
    if m is None or not 1 <= int(m.group("port")) <= 65535:
        raise InputError("--coordinator", None, f"expected HOST:PORT (port 1-65535), got "
                         f"{coordinator!r}")  # fmt: skip
    if int(num_processes) < 1:
        raise InputError("--num-processes", None, f"must be >= 1, got {num_processes}")
    if not 0 <= int(process_id) < int(num_processes):
        raise InputError("--process-id", None, f"must be in 0..{int(num_processes) - 1} "
                         f"(--num-processes {num_processes}), got {process_id}")  # fmt: skip
    return int(num_processes) > 1


#: How long a process waits for the others to join a job [s] (the CLI: ``--wait-s``).
JOIN_TIMEOUT_S = 300.0


def initialize(
    coordinator: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    timeout_s: float = JOIN_TIMEOUT_S,
) -> tuple[int, int]:
    """Joins this process to a job of several processes (``jax.distributed.initialize``).

    The only call of ``jax.distributed.initialize`` in jaxslip; call it before
    any JAX computation. With none of the three settings and no launcher that
    started several processes (``cluster_size``), it does nothing: one
    process, exactly as without it. Under SLURM (``srun``) or Open MPI
    (``mpirun``) with several tasks, JAX detects the settings by itself. On
    the CPU, XLA's collectives across processes are gloo's.

    Args:
      coordinator: HOST:PORT of process 0 (the coordinator service listens there).
      num_processes: number of processes N.
      process_id: this process's index K, 0 ≤ K < N.
      timeout_s: how long to wait for every process to join [s].

    Returns:
      (process index, process count).

    Raises:
      InputError: bad settings (``check_processes``), or the job could not be
        joined (the coordinator unreachable, a process missing).
    """
    explicit = check_processes(coordinator, num_processes, process_id)
    if jax.distributed.is_initialized():
        return jax.process_index(), jax.process_count()
    if not explicit and cluster_size() <= 1:
        return 0, 1
    # CPU arrays of several processes (tests, CPU hosts): gloo; accelerators keep theirs
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    kwargs = (dict(coordinator_address=coordinator, num_processes=int(num_processes),
                   process_id=int(process_id)) if explicit else {})  # fmt: skip
    try:
        jax.distributed.initialize(**kwargs, initialization_timeout=max(1, math.ceil(timeout_s)))
    except (RuntimeError, ValueError) as err:  # XlaRuntimeError is a RuntimeError
        where = coordinator or "the launcher's coordinator"
        raise InputError("--coordinator", None, f"could not join the job at {where}: "
                         f"{str(err).splitlines()[0][:300]}") from None  # fmt: skip
    return jax.process_index(), jax.process_count()


def join_timeout_message(coordinator, num_processes, process_id, timeout_s: float) -> str:
    """What to say when not every process of a job joined within ``timeout_s``.

    (``jax.distributed.initialize`` aborts the process at its own timeout, which
    Python cannot catch: the CLI says this, and exits, just before.)
    """
    others = [k for k in range(int(num_processes)) if k != int(process_id)]
    names = ", ".join(str(k) for k in others)
    return (f"--num-processes: {num_processes} processes expected at {coordinator}, but not "
            f"every one joined within {timeout_s:g} s (--wait-s): start "
            f"process{'es' if len(others) > 1 else ''} {names} (--process-id) with the same "
            "--coordinator and --num-processes")  # fmt: skip


def is_lead() -> bool:
    """Whether this process writes a job's single outputs (process 0; always, alone)."""
    return jax.process_index() == 0


def owned(n_items: int, process: int | None = None, count: int | None = None) -> list[int]:
    """The items (chunks, blocks) of ``range(n_items)`` a process owns: item c is c mod count's.

    A pure function of its arguments (default: this process and the job's
    process count), so every process knows every other's share and no two
    own the same item.
    """
    process = jax.process_index() if process is None else int(process)
    count = jax.process_count() if count is None else int(count)
    return list(range(process, int(n_items), count))


def job_mesh(devices: Devices = None) -> Mesh:
    """1-D mesh with axis ``AXIS`` over the first N local devices of every process.

    Devices in process order, so that process K holds the K-th block of a
    rollout axis split over the mesh. With one process, or given devices or
    a mesh, it is ``rollout_mesh(devices)``.

    Args:
      devices: a count N per process (None: all local devices), or as
        ``rollout_mesh`` takes it.

    Raises:
      InputError: a count out of range (``local_devices``).
    """
    if jax.process_count() == 1 or not (devices is None or isinstance(devices, int | np.integer)):
        return rollout_mesh(devices)
    n = len(local_devices(None if devices is None else int(devices)))
    chosen = [
        d
        for p in range(jax.process_count())
        for d in [d for d in jax.devices() if d.process_index == p][:n]
    ]
    return Mesh(np.asarray(chosen, dtype=object), (AXIS,))


def to_host(tree):
    """``jax.device_get`` that also takes arrays spread over several processes.

    An array split over other processes' devices is gathered first
    (``multihost_utils.process_allgather``); every other leaf is fetched as
    ``jax.device_get`` fetches it.
    """

    def get(x):
        if isinstance(x, jax.Array) and not (x.is_fully_addressable or x.is_fully_replicated):
            from jax.experimental import multihost_utils

            return np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return jax.device_get(x)

    return jax.tree.map(get, tree)


def from_lead(values: np.ndarray) -> np.ndarray:
    """Process 0's ``values`` on every process (a decision all must share); alone, as given."""
    if jax.process_count() == 1:
        return np.asarray(values)
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.broadcast_one_to_all(np.asarray(values)))


def local_devices(count: int | None = None) -> list[jax.Device]:
    """The first ``count`` local devices of the default backend (default: all).

    Args:
      count: number of devices, 1 ≤ count ≤ ``len(jax.local_devices())``.

    Raises:
      InputError: ``count`` out of range (names the ``devices`` setting).
    """
    devices = jax.local_devices()
    if count is None:
        return list(devices)
    if not 1 <= int(count) <= len(devices):
        raise InputError(
            "devices",
            None,
            f"asked for {count} devices, this process has {len(devices)} local "
            f"{jax.default_backend()} device(s)",
        )
    return list(devices[: int(count)])


def rollout_mesh(devices: Devices = None) -> Mesh:
    """1-D mesh with axis ``AXIS`` over a device selection.

    Args:
      devices: a count (the first N local devices), a sequence of devices, a
        ``Mesh`` (returned as it is), or None (all local devices).
    """
    if isinstance(devices, Mesh):
        return devices
    if devices is None or isinstance(devices, int | np.integer):
        devices = local_devices(None if devices is None else int(devices))
    return Mesh(np.asarray(list(devices), dtype=object), (AXIS,))


def rollout_sharding(mesh: Mesh, axis: int = 0) -> NamedSharding:
    """The rollout axis (``axis``, default the leading one) split over the mesh, others whole."""
    return NamedSharding(mesh, PartitionSpec(*([None] * axis), AXIS))


def replicated(mesh: Mesh) -> NamedSharding:
    """A whole copy on every device of the mesh."""
    return NamedSharding(mesh, PartitionSpec())


def padded_size(n: int, mesh: Mesh) -> int:
    """``n`` rounded up to a multiple of the mesh's device count."""
    d = mesh.devices.size
    return -(-int(n) // d) * d


def pad_rollouts(tree, size: int):
    """Pads every leaf's leading axis to ``size`` by repeating its first row.

    Works on numpy and JAX arrays (and PRNG key arrays); leaves already of
    ``size`` rows are returned as they are.
    """

    def pad(x):
        n = x.shape[0]
        if n == size:
            return x
        if n > size or n == 0:
            raise ValueError(f"cannot pad {n} rollouts to {size}")
        idx = np.concatenate([np.arange(n), np.zeros(size - n, np.int64)])
        return x[idx]

    return jax.tree.map(pad, tree)


def shard_rollouts(tree, mesh: Mesh):
    """``device_put`` of every leaf with its leading axis split over the mesh.

    Every leaf's leading axis must be a multiple of the device count
    (``pad_rollouts``).
    """
    return jax.device_put(tree, rollout_sharding(mesh))


def replicate(tree, mesh: Mesh):
    """``device_put`` of every leaf whole on every device of the mesh."""
    return jax.device_put(tree, replicated(mesh))


def constrain_rollouts(tree, mesh: Mesh):
    """Inside ``jit``: asks for every leaf's leading axis to be split over the mesh.

    Any leading size is accepted (XLA pads uneven splits internally).
    """
    return jax.lax.with_sharding_constraint(tree, rollout_sharding(mesh))


def describe(mesh: Mesh) -> dict:
    """JSON-able record of the devices a computation used (for manifests and provenance)."""
    devices = list(mesh.devices.flat)
    return {
        "devices_used": len(devices),
        "device_ids": [int(d.id) for d in devices],
        "device_kinds": sorted({d.device_kind for d in devices}),
        "process_index": int(jax.process_index()),
        "process_count": int(jax.process_count()),
    }
