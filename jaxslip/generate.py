"""Simulating a scenario into a dataset: from ``jaxslip.model`` to ``jaxslip.data``.

``generate_dataset`` writes a scenario's rollouts as a dataset directory
(resumable, atomic chunks; what ``jaxslip simulate`` runs);
``simulate_scenario`` returns them in memory as the ``data.MemoryDataset``
that ``data.load_rollouts`` would give for that directory (and writes the
directory too when asked), so that ``jaxslip tune --simulate`` needs no round
trip through the disk.

Rollouts run in batches of ``batch`` rollouts (one chunk of the dataset
each, simulated at once on each device); a chunk is written by a background
thread while the next one simulates.

The settings of a simulation and what it records are ``jaxslip.simjob``'s
(``SimJob``, ``RECORD_DEFAULT``, ``header``); rollouts reduced on the device
without a dataset are ``jaxslip.on_device``'s (``Simulation``). Both are
importable from here too.
"""

import concurrent.futures
from collections.abc import Callable, Sequence

import jax
import numpy as np

from jaxslip import data, sharding
from jaxslip.errors import InputError
from jaxslip.model import labels, randomize
from jaxslip.model import physics as phys
from jaxslip.on_device import Simulation
from jaxslip.robots.robot import Robot
from jaxslip.simjob import (
    RECORD_ALL,
    RECORD_CHOICES,
    RECORD_DEFAULT,
    SimJob,
    chunk_share,
    gait_names,
    header,
    record_fields,
    robot_of,
    simulate_chunks,
)


def _run(
    plan: SimJob,
    out_dir,
    keep: bool,
    on_progress: Callable[[int, int], None] | None,
    devices: sharding.Devices,
    wait_s: float = data.WAIT_S,
) -> tuple[dict, dict | None]:
    """Simulates (and writes, with ``out_dir``) a plan; returns (manifest, arrays or None).

    Several processes (``jax.process_count() > 1``): this process simulates
    the chunks it owns (``chunk_share``) into the shared ``out_dir``; process 0
    writes the manifest when all exist, the others wait for it
    (``data.DatasetWriter(shared=True)``); with ``keep`` every process then
    reads the whole dataset from the folder. Progress counts this process's
    chunks only.
    """
    if plan.deterministic:
        phys.set_deterministic(plan.physics)
    mesh = sharding.rollout_mesh(phys.rollout_devices(plan.physics, devices))
    head = header(plan, mesh)
    process, count = jax.process_index(), jax.process_count()
    shared = count > 1  # several processes: each writes its chunks of one folder
    if shared and out_dir is None:
        raise InputError("--save-data", None, f"{count} processes simulate into one dataset "
                         "folder on storage they all see; name it (--save-data DIR)")  # fmt: skip
    writer = (
        data.DatasetWriter(out_dir, head, shared=shared, lead=process == 0, compress=plan.compress)
        if out_dir is not None
        else None
    )
    mine = sharding.owned(plan.n_chunks, process, count)
    total = sum(plan.chunk_rollouts(b)[1] for b in mine) * plan.n_steps
    keep_here = keep and not shared  # several processes: all read the folder at the end
    full: dict[str, np.ndarray] = {}

    def keep_chunk(b, arrays):
        if not keep_here:
            return
        first = b * plan.batch
        if plan.n_chunks == 1:
            full.update(arrays)  # the one chunk is the dataset: no copy
            return
        for k, v in arrays.items():
            if k == "t":
                full[k] = v
                continue
            if k not in full:
                full[k] = np.empty((plan.rollouts,) + v.shape[1:], v.dtype)
            full[k][first : first + v.shape[0]] = v

    done = 0  # rollouts finished (of this process's chunks)
    todo = []
    for b in mine:
        if writer is not None and writer.has_chunk(b):
            done += plan.chunk_rollouts(b)[1]
            if keep_here:
                keep_chunk(b, _read_chunk(writer, b))
            if on_progress is not None:
                on_progress(done * plan.n_steps, total)
        else:
            todo.append(b)

    def on_steps(count, steps):
        if on_progress is not None:
            on_progress(done * plan.n_steps + count * steps, total)

    counts = {"rollouts": 0, "valid": 0}
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        pending = []
        for b, arrays in simulate_chunks(plan, todo, mesh, on_steps):
            keep_chunk(b, arrays)
            if writer is not None:
                # the write overlaps the next chunk's simulation; at most two
                # chunks wait in host memory
                while len(pending) >= 2:
                    pending.pop(0).result()
                pending.append(pool.submit(writer.write_chunk, b, arrays))
            c = int(arrays["valid"].shape[0])
            done += c
            counts["rollouts"] += c
            counts["valid"] += int(np.sum(arrays["valid"]))
            del arrays
        for f in pending:
            f.result()
    if writer is not None and writer.lead:
        manifest = writer.finish(n_chunks=plan.n_chunks, wait_s=wait_s)
    elif writer is not None:
        manifest = writer.wait_complete(plan.n_chunks, wait_s)
    else:
        n_valid = int(np.sum(full["valid"]))
        manifest = {
            **head,
            "format_version": data.FORMAT_VERSION,
            "complete": True,
            "counts": {
                "rollouts": plan.rollouts,
                "valid": n_valid,
                "invalid": plan.rollouts - n_valid,
            },
            "keys": sorted(full),
            "chunks": [],
            "in_memory": True,
        }
    if keep and shared:
        full = data.load_rollouts(out_dir)
    if writer is not None:  # this process's damaged chunks, written again (not on disk)
        manifest = {**manifest, "regenerated": sorted(writer.regenerated, key=lambda r: r["index"])}
    return manifest, (full if keep else None)


def _read_chunk(writer: data.DatasetWriter, b: int) -> dict:
    """A chunk already on disk (``writer.has_chunk`` checked it), read and checked again."""
    entry = next((c for c in writer.chunks if c["index"] == b), None)
    return data.read_chunk(writer.dir / data.chunk_name(b), entry, None, writer.keys)


def generate_dataset(
    out_dir,
    scenario: str,
    rollouts: int,
    seconds: float,
    seed: int,
    batch: int = 8,
    chunk_steps: int = 1000,
    v_slip: float = labels.V_SLIP_MPS,
    noise_scale: float = 1.0,
    on_progress: Callable[[int, int], None] | None = None,
    devices: sharding.Devices = None,
    record: str | Sequence[str] = "default",
    robot: Robot | str | None = None,
    physics: str = phys.DEFAULT,
    randomization: randomize.Randomization | None = None,
    wait_s: float = data.WAIT_S,
) -> dict:
    """Simulates a scenario and writes it as a dataset (``jaxslip.data``).

    Rollouts run in batches of ``batch``; each batch is one chunk on disk,
    written atomically while the next batch simulates. Rerunning with the
    same arguments resumes: chunks already on disk are skipped; a directory
    holding another run (scenario, seed, counts, config — which includes the
    batch, the physics settings and the recorded fields) is refused, so a
    dataset never mixes layouts. The last batch is padded to ``batch`` with
    repeats (so nothing recompiles) and the padding is dropped.

    With several devices, each simulates one batch (chunk) at a time, so D
    devices run D chunks at once. Every device then runs the program one
    device runs on ``batch`` rollouts, and the chunks on disk are the same,
    bit for bit, on any number of devices (the same seed gives the same
    rollouts; a run may be resumed on other devices). The manifest's
    ``device`` records the devices used (``devices_used``).

    Args:
      out_dir: dataset directory.
      scenario: a name of ``scenarios.SCENARIOS``.
      rollouts: number of rollouts N.
      seconds: duration of each rollout [s].
      seed: dataset seed; rollout i depends only on (seed, i).
      batch: rollouts per chunk, simulated at once on each device.
      chunk_steps: physics steps per compiled time chunk.
      v_slip: slip label threshold [m/s].
      noise_scale: multiplies the sensor noise levels (``scenarios.rollout_params``).
      on_progress: optional callback ``on_progress(rollout_steps_done, total)``.
      devices: device selection (``sharding.rollout_mesh``; default: all
        local devices).
      record: the time series to keep (``record_fields``): ``"default"``,
        ``"all"`` or field names.
      robot: the robot (a ``Robot``, a shipped name or a spec path; default
        ``robots.DEFAULT``).
      physics: the physics implementation (``jaxslip.model.physics``): ``"mjx"``
        (default) or ``"warp"`` (MuJoCo Warp, needs warp-lang; one device). It
        is part of the dataset's identity (the manifest's
        ``config.physics.implementation``): a resume with the other is refused.
      randomization: the sim-to-real factors (``randomize.parse`` of
        ``--randomize`` / ``--shift``; SPEC §14); None: none. Each rollout's
        values are recorded as ``factor_<name>`` arrays.
      wait_s: several processes: how long to wait for another process's next
        chunk (process 0, before it writes the manifest), or for the manifest
        (the others) before giving up [s].

    Several processes (``sharding.initialize``): each simulates its share of
    the chunks (``chunk_share``: chunk c on process c mod P) into the same
    ``out_dir`` on shared storage, on its own local devices, so the chunks are
    those of one process, bit for bit; process 0 writes the manifest once
    every chunk's file exists, and every process returns it. A rerun of the
    same job (any number of processes) resumes: chunks whose files exist are
    skipped.

    A resume checks each chunk it keeps (``data.DatasetWriter.has_chunk``:
    size and checksum where the manifest records them, else that it is a
    whole archive) and writes a damaged one again, the same bytes as the
    original (same seed).

    Returns:
      The final manifest (dict), plus ``regenerated``: the chunks this process
      found damaged and wrote again, each ``{"index", "file", "problem"}``
      (a list, empty for none; this key is not written to the manifest file).
    """
    job = SimJob.make(scenario, rollouts, seconds, seed, batch, chunk_steps, v_slip, noise_scale,
                      record, robot, physics, randomization)  # fmt: skip
    return write_job(job, out_dir, on_progress, devices, wait_s)


def write_job(
    job: SimJob,
    out_dir,
    on_progress: Callable[[int, int], None] | None = None,
    devices: sharding.Devices = None,
    wait_s: float = data.WAIT_S,
) -> dict:
    """Simulates ``job`` into the folder ``out_dir``; the manifest (``generate_dataset``)."""
    return _run(job, out_dir, False, on_progress, devices, wait_s)[0]


def simulate_scenario(
    scenario: str,
    rollouts: int,
    seconds: float,
    seed: int,
    batch: int = 8,
    chunk_steps: int = 1000,
    v_slip: float = labels.V_SLIP_MPS,
    noise_scale: float = 1.0,
    on_progress: Callable[[int, int], None] | None = None,
    devices: sharding.Devices = None,
    record: str | Sequence[str] = "default",
    out_dir=None,
    robot: Robot | str | None = None,
    physics: str = phys.DEFAULT,
    randomization: randomize.Randomization | None = None,
    wait_s: float = data.WAIT_S,
) -> data.MemoryDataset:
    """Simulates a scenario into memory; the same arrays a dataset directory loads to.

    Same arguments and rollouts as ``generate_dataset`` (rollout i depends
    only on (seed, i), ``batch`` and ``physics``); with ``out_dir`` the
    dataset is also written there (and resumed from there). Several
    processes need ``out_dir`` (shared storage): each simulates its chunks
    there, as ``generate_dataset`` does, and then every process reads the
    whole dataset back from it.

    Returns:
      ``data.MemoryDataset``: its ``arrays`` equal ``data.load_rollouts`` of
      the directory ``generate_dataset`` would write, its ``manifest`` that
      directory's manifest (``in_memory`` True and no chunk list without
      ``out_dir``).
    """
    job = SimJob.make(scenario, rollouts, seconds, seed, batch, chunk_steps, v_slip, noise_scale,
                      record, robot, physics, randomization)  # fmt: skip
    return simulate_job(job, out_dir, on_progress, devices, wait_s)


def simulate_job(
    job: SimJob,
    out_dir=None,
    on_progress: Callable[[int, int], None] | None = None,
    devices: sharding.Devices = None,
    wait_s: float = data.WAIT_S,
) -> data.MemoryDataset:
    """Simulates ``job`` into memory (``simulate_scenario``; with ``out_dir`` also on disk)."""
    manifest, arrays = _run(job, out_dir, True, on_progress, devices, wait_s)
    name = (
        f"<{job.robot.name} {job.scenario} simulated in memory: seed {job.seed}, "
        f"{job.rollouts} rollouts>"
        if out_dir is None
        else data.describe(out_dir)
    )
    return data.MemoryDataset(manifest=manifest, arrays=arrays, name=name)


__all__ = [
    "RECORD_ALL",
    "SimJob",
    "Simulation",
    "chunk_share",
    "RECORD_CHOICES",
    "RECORD_DEFAULT",
    "gait_names",
    "generate_dataset",
    "record_fields",
    "robot_of",
    "simulate_job",
    "simulate_scenario",
    "write_job",
]
