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

What is recorded (``record``): ``"default"`` keeps the time series that the
detectors, the tuner and the evaluation read (``RECORD_DEFAULT``);
``"all"`` keeps every ``simulate.Record`` field, including the raw label
quantities of SPEC §8 (``contact_force_n``, ``foot_vel_w``) and the joint
targets (``q_des``, ``qd_des``) and trunk position (``base_pos_w``); or a list
of field names. Every dataset also holds ``t``, ``valid``, ``rollout_index``
and ``gait`` (N,) ``'<U5'`` ("crawl" or "trot"); the manifest lists its keys.
"""

import concurrent.futures
import dataclasses
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip import data, robots, sharding
from jaxslip.errors import InputError
from jaxslip.model import gait, labels, randomize, scenarios, sensors, simulate
from jaxslip.model import physics as phys
from jaxslip.robots.robot import Robot

# What the default dataset keeps: everything a reader of the dataset uses, less what it
# derives on reading (``data.DERIVED``: ``foot_pos_b`` and ``foot_vel_b``, the forward
# kinematics of the measured joints q and qd, 22 % of the bytes).
RECORD_DEFAULT = (
    # thesis detector (SPEC §4); the state estimator (SPEC §11) also reads the feet
    "foot_pos_des_b",
    "foot_vel_des_b",
    # contact estimate from torques (SPEC §3)
    "q",
    "qd",
    "tau",
    "gravity_b",
    # IMU: the state estimator and Focchi's multi-leg rule
    "imu_gyro_b",
    "imu_acc_b",
    # labels and metrics; scenario factors
    "contact_true",
    "slip_label",
    "foot_mu",
    "stance_planned",
    # trunk truth: the estimator's base-velocity error, Focchi multi-leg, factors
    "base_quat_w",
    "base_vel_w",
)
RECORD_ALL = simulate.RECORD_FIELDS
RECORD_CHOICES = ("default", "all")
GAIT_NAMES = {gait.CRAWL: "crawl", gait.TROT: "trot"}
PER_ROLLOUT_KEYS = ("valid", "rollout_index", "gait")


def robot_of(robot: Robot | str | None) -> Robot:
    """A ``Robot`` of a robot, a shipped name or a spec path (None: ``robots.DEFAULT``)."""
    if isinstance(robot, Robot):
        return robot
    return robots.load(robots.DEFAULT if robot is None else robot)


def record_fields(record: str | Sequence[str] = "default") -> tuple[str, ...]:
    """The ``simulate.Record`` fields a ``record`` choice keeps, in ``Record`` order.

    Args:
      record: ``"default"`` (``RECORD_DEFAULT``), ``"all"``, or field names
        (a comma-separated string or a sequence).

    Raises:
      InputError: an unknown field name (``--record``).
    """
    if isinstance(record, str):
        if record == "default":
            wanted = set(RECORD_DEFAULT)
        elif record == "all":
            wanted = set(RECORD_ALL)
        else:
            wanted = {f.strip() for f in record.split(",") if f.strip()}
    else:
        wanted = set(record)
    unknown = sorted(wanted - set(RECORD_ALL))
    if unknown or not wanted:
        what = f"unknown field {unknown[0]!r}" if unknown else "names no field"
        raise InputError(
            "--record",
            None,
            f"{what}; expected {' or '.join(RECORD_CHOICES)} or names of {list(RECORD_ALL)}",
        )
    return tuple(f for f in RECORD_ALL if f in wanted)


def gait_names(params: simulate.RolloutParams) -> np.ndarray:
    """(N,) ``'<U5'`` gait of each rollout ("crawl" or "trot")."""
    codes = np.asarray(params.gait.gait)
    return np.array([GAIT_NAMES[int(c)] for c in codes.reshape(-1)], "<U5")


def solver_settings(robot: Robot, model=None, implementation: str = phys.DEFAULT) -> dict:
    """The physics settings that shape the rollouts (part of a dataset's identity).

    ``implementation``: the physics implementation (``jaxslip.model.physics``:
    ``"mjx"`` or ``"warp"``), so that a dataset is never resumed with the other.
    """
    model = robot.mj_model() if model is None else model
    opt = model.opt
    return {
        "implementation": implementation,
        "timestep_s": float(opt.timestep),
        "solver": int(opt.solver),
        "iterations": int(opt.iterations),
        "ls_iterations": int(opt.ls_iterations),
        "tolerance": float(opt.tolerance),
        "cone": int(opt.cone),
        "integrator": int(opt.integrator),
    }


def header(job: "SimJob", mesh=None) -> dict:
    """The manifest fields that identify a simulated dataset, and its provenance.

    ``randomization`` (when any factor is active) is part of the identity as
    ``config.randomization`` (ranges and fixed values, SPEC §14).

    ``robot`` is the runtime part of the robot (``Robot.to_config``: name, digest,
    joint names, kinematic chain), so that every later stage — contact from
    torques, kinematics, the exported config — reads the robot from the dataset.
    ``deterministic`` (when on) is part of the identity too; ``compression`` is not
    (each chunk's file says how it is stored).
    """
    robot, randomization = job.robot, job.randomization
    config = {
        # float32 results differ with the batch size at round-off level (XLA
        # compiles per shape), so the batch is part of the identity: a resume
        # with another --batch is refused instead of mixing layouts
        "batch_rollouts": job.batch,
        "chunk_steps": job.chunk_steps,
        "noise_scale": job.noise_scale,
        "timestep_s": robot.timestep_s,
        "physics": solver_settings(robot, implementation=job.physics),
        "record": list(job.fields),
        "stored_half": [f for f in job.fields if f in data.STORED_HALF],
        "gait_defaults": {"stand_s": gait.STAND_S, "ramp_s": gait.RAMP_S},
    }
    if job.deterministic:
        config["deterministic"] = True
    if job.scenario == "random":
        config["random_ranges"] = dataclasses.asdict(scenarios.RandomRanges.for_robot(robot))
    if randomization:
        config["randomization"] = randomization.to_json()
    head = {
        "robot": robot.to_config(),
        "scenario": job.scenario,
        "seed": job.seed,
        "rollouts": job.rollouts,
        "seconds": job.seconds,
        "config": config,
        "labels": {
            "v_slip": job.v_slip,
            "f_contact_min_n": robot.defaults.label_contact_min_n,
            "fall_height_m": robot.defaults.fall_height_m,
            "fall_angle_rad": robot.defaults.fall_angle_rad,
        },
        "versions": data.versions(),
        "device": data.device_info(mesh),
    }
    if job.compress:
        head["compression"] = data.COMPRESSION
    return head


@dataclasses.dataclass(frozen=True)
class SimJob:
    """One simulation's settings: what ``jaxslip simulate`` and ``tune --simulate`` run.

    The one value that carries them from the command line to the manifest's
    ``header`` (build it with ``SimJob.make``, which checks them).

    Attributes:
      robot: the robot.
      scenario: a name of ``scenarios.SCENARIOS``.
      rollouts: number of rollouts N.
      seconds: duration of each rollout [s].
      seed: dataset seed; rollout i depends only on (seed, i).
      batch: rollouts per chunk, simulated at once on each device.
      chunk_steps: physics steps per compiled time chunk.
      v_slip: slip label threshold [m/s] (SPEC §8).
      noise_scale: multiplies the sensor noise levels (``scenarios.rollout_params``).
      fields: the ``simulate.Record`` fields kept (``record_fields``).
      physics: the physics implementation (``jaxslip.model.physics``).
      randomization: the sim-to-real factors (SPEC §14).
      deterministic: GPU runs whose results a seed fixes bit for bit
        (``physics.deterministic``; recorded in the manifest's ``config``).
      compress: chunks stored deflate-compressed (same arrays; ``data.DatasetWriter``).
    """

    robot: Robot
    scenario: str
    rollouts: int
    seconds: float
    seed: int
    batch: int = 8
    chunk_steps: int = 1000
    v_slip: float = labels.V_SLIP_MPS
    noise_scale: float = 1.0
    fields: tuple[str, ...] = ()
    physics: str = phys.DEFAULT
    randomization: randomize.Randomization = randomize.NOMINAL
    deterministic: bool = False
    compress: bool = False

    @classmethod
    def make(
        cls,
        scenario: str,
        rollouts: int,
        seconds: float,
        seed: int,
        batch: int = 8,
        chunk_steps: int = 1000,
        v_slip: float = labels.V_SLIP_MPS,
        noise_scale: float = 1.0,
        record: str | Sequence[str] = "default",
        robot: Robot | str | None = None,
        physics: str = phys.DEFAULT,
        randomization: randomize.Randomization | None = None,
        deterministic: bool = False,
        compress: bool = False,
    ) -> "SimJob":
        """A checked ``SimJob``.

        ``robot``: a ``Robot``, shipped name or spec path; ``record``: ``record_fields``'
        choice; the rest as the attributes.

        Raises:
          InputError: an unknown physics implementation, scenario or record field.
        """
        phys.check(physics)
        if scenario not in scenarios.SCENARIOS:
            raise InputError("--scenario", None, f"unknown scenario {scenario!r}; one of "
                             f"{list(scenarios.SCENARIOS)}")  # fmt: skip
        return cls(
            robot=robot_of(robot), scenario=scenario, rollouts=int(rollouts),
            seconds=float(seconds), seed=int(seed), batch=int(batch),
            chunk_steps=int(chunk_steps), v_slip=float(v_slip), noise_scale=float(noise_scale),
            fields=record_fields(record), physics=physics,
            randomization=randomize.NOMINAL if randomization is None else randomization,
            deterministic=bool(deterministic), compress=bool(compress),
        )  # fmt: skip

    @property
    def n_steps(self) -> int:
        """Physics steps per rollout."""
        return int(round(self.seconds / self.robot.timestep_s))

    @property
    def n_chunks(self) -> int:
        """Chunks of the dataset (``batch`` rollouts each, the last padded)."""
        return -(-self.rollouts // self.batch)

    def chunk_rollouts(self, b: int) -> tuple[np.ndarray, int]:
        """Rollout indices of chunk b (padded to ``batch`` by repeats) and how many are real."""
        first = b * self.batch
        idx = np.arange(first, first + self.batch)
        return np.where(idx < self.rollouts, idx, first), min(self.batch, self.rollouts - first)


def chunk_share(
    rollouts: int, batch: int, process: int | None = None, count: int | None = None
) -> list[tuple[int, int, int]]:
    """The chunks one process of a job simulates: (chunk, first rollout, end) for each.

    Chunk c holds rollouts [c · batch, min((c + 1) · batch, rollouts)) and is
    simulated by process c mod count (``sharding.owned``); default: this
    process of this job.
    """
    n_chunks = -(-int(rollouts) // int(batch))
    return [(c, c * batch, min((c + 1) * batch, rollouts))
            for c in sharding.owned(n_chunks, process, count)]  # fmt: skip


def _simulate_chunks(
    plan: SimJob, todo: list[int], mesh, on_steps: Callable[[int, int], None], to_host=True
) -> Iterator[tuple[int, dict]]:
    """Yields (chunk index, arrays) for the chunks ``todo``, D at a time on D devices.

    Every device simulates exactly ``batch`` rollouts, the program one device
    runs, so the chunks are the same on any number of devices; a short group
    repeats its first chunk (results dropped). ``on_steps(count, steps)``
    reports ``steps`` simulated for the ``count`` real rollouts of the group.
    """
    mx = simulate.make_model(plan.robot, physics=plan.physics)
    n_dev = mesh.devices.size
    for g in range(0, len(todo), n_dev):
        group = todo[g : g + n_dev]
        chunks = [plan.chunk_rollouts(b) for b in group]
        padded = chunks + [chunks[0]] * (n_dev - len(group))
        # params and keys chunk by chunk, exactly as on one device
        per_chunk = [
            scenarios.rollout_params(
                plan.robot, plan.scenario, plan.seed, i, plan.seconds, plan.noise_scale,
                randomization=plan.randomization,
            )
            for i, _ in padded
        ]  # fmt: skip
        params = jax.tree.map(lambda *x: jnp.concatenate(x), *per_chunk)
        keys = jnp.concatenate([scenarios.sim_keys(plan.seed, i) for i, _ in padded])
        count = sum(c for _, c in chunks)
        out = simulate.simulate_batch(
            plan.robot,
            mx,
            params,
            keys,
            plan.n_steps,
            plan.chunk_steps,
            plan.v_slip,
            lambda steps, count=count: on_steps(count, steps),
            mesh,
            plan.fields,
            to_host,
            tuple(f for f in plan.fields if f in data.STORED_HALF),
        )
        for j, (b, (idx, c)) in enumerate(zip(group, chunks, strict=True)):
            rows = slice(j * plan.batch, j * plan.batch + c)
            arrays = {k: (v if k == "t" else v[rows]) for k, v in out.items()}
            arrays["rollout_index"] = idx[:c].astype(np.int64)
            arrays["gait"] = gait_names(per_chunk[j])[:c]
            if plan.randomization:
                arrays = _log_factors(plan, arrays, per_chunk[j].factors, c)
            yield b, arrays
        del out


def _log_factors(plan: SimJob, arrays: dict, factors: dict, count: int) -> dict:
    """A chunk's arrays with its factors recorded and the host-side ones applied.

    Per rollout: ``factor_<name>`` (N,) (directions ``factor_<name>_dir``), the
    IMU's delay and bias random walks (``sensors.imu_degrade``); per dataset:
    the log's clock (``sensors.log_clock``: rate, jitter, dropped samples),
    which keeps a subset of the time rows and stamps them. The IMU's degradation adds in
    float32 (``data.widen``), then the series go back to their stored dtypes.
    """
    factors = {k: np.asarray(v)[:count] for k, v in factors.items()}
    stored = {k: v.dtype for k, v in arrays.items()}
    arrays = sensors.imu_degrade(data.widen(arrays), factors, plan.robot.timestep_s, plan.seed)
    arrays = {k: v.astype(stored[k]) if stored[k] == np.float16 else v for k, v in arrays.items()}
    arrays.update(randomize.host_factors(factors))
    rand = plan.randomization
    clock = [rand.dataset_value(n) for n in ("log_rate_hz", "timestamp_jitter_s", "drop_rate")]
    if any(clock):
        rows, t = sensors.log_clock(arrays["t"], *clock, plan.seed)
        skip = set(PER_ROLLOUT_KEYS) | {"t"} | {k for k in arrays if k.startswith("factor_")}
        arrays = {k: v if k in skip else np.ascontiguousarray(v[:, rows])
                  for k, v in arrays.items()}  # fmt: skip
        arrays["t"] = t
    return arrays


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
        for b, arrays in _simulate_chunks(plan, todo, mesh, on_steps):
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


class Simulation(NamedTuple):
    """Rollouts simulated for a consumer on the device, which reads them as a dataset.

    ``tune``, ``evaluate`` and ``sweep --simulate`` (``jaxslip.tune.pipeline``): each
    chunk's records stay where they were simulated and are reduced there (``reduce``);
    only what the reduction brings to the host (counts, factors) comes back.

    Attributes:
      job: the simulation (no sim-to-real factors: those apply on the host,
        ``on_device`` says whether a job can).
      on_progress: ``on_progress(rollout_steps_done, total)``.
      devices: the simulation's devices (``sharding.rollout_mesh``).
    """

    job: SimJob
    on_progress: Callable[[int, int], None] | None = None
    devices: sharding.Devices = None

    def __str__(self) -> str:
        j = self.job
        return f"<{j.robot.name} {j.scenario} simulated on the device: seed {j.seed}, " \
               f"{j.rollouts} rollouts>"  # fmt: skip

    @property
    def manifest(self) -> dict:
        """The manifest fields that identify the rollouts (``header``; no counts)."""
        return {"format_version": data.FORMAT_VERSION, **header(self.job)}

    def keys(self) -> set[str]:
        """The series each chunk gives (recorded and derived) and the per-rollout keys."""
        stored = set(self.job.fields) | {"t", *PER_ROLLOUT_KEYS}
        return stored | data.derivable(stored)

    def reduce(self, reduce: Callable[[dict, dict], Any]) -> tuple[dict, list]:
        """Simulates chunk by chunk; ``reduce(arrays, manifest)`` of each on the device.

        ``arrays`` holds the chunk's records as JAX arrays (``t``, ``valid``,
        ``rollout_index`` and ``gait`` on the host), as a dataset's chunk would (derived
        series not added: the reduction asks ``data.DERIVED`` for them).

        Returns:
          (the manifest, with its counts; the reductions, in chunk order).
        """
        job = self.job
        if job.deterministic:
            phys.set_deterministic(job.physics)
        mesh = sharding.rollout_mesh(phys.rollout_devices(job.physics, self.devices))
        head = {**header(job, mesh), "format_version": data.FORMAT_VERSION, "complete": True,
                "chunks": [], "in_memory": True, "keys": sorted(self.keys())}  # fmt: skip
        total, done, parts = job.rollouts * job.n_steps, 0, []
        valid = 0

        def on_steps(count, steps):
            if self.on_progress is not None:
                self.on_progress(done * job.n_steps + count * steps, total)

        for _, arrays in _simulate_chunks(job, list(range(job.n_chunks)), mesh, on_steps,
                                          to_host=False):  # fmt: skip
            parts.append(reduce(data.widen(arrays), head))
            done += int(arrays["valid"].shape[0])
            valid += int(np.sum(arrays["valid"]))
        head["counts"] = {"rollouts": job.rollouts, "valid": valid, "invalid": job.rollouts - valid}
        return head, parts

    @staticmethod
    def on_device(job: SimJob) -> bool:
        """Whether ``job`` can be reduced on the device.

        Not with sim-to-real factors: they apply on the host (``_log_factors``).
        """
        return not job.randomization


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
