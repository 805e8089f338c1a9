"""One simulation's settings (``SimJob``), its manifest header, and its chunks simulated.

``SimJob`` carries the settings of ``jaxslip simulate`` and ``tune --simulate``
from the command line to the manifest (``header``); ``simulate_chunks`` runs
its chunks on the devices, for ``jaxslip.generate`` (a dataset, on disk or in
memory) and ``jaxslip.on_device`` (reduced where it was simulated).

What is recorded (``record``): ``"default"`` keeps the time series that the
detectors, the tuner and the evaluation read (``RECORD_DEFAULT``);
``"all"`` keeps every ``simulate.Record`` field, including the raw label
quantities of SPEC §8 (``contact_force_n``, ``foot_vel_w``) and the joint
targets (``q_des``, ``qd_des``) and trunk position (``base_pos_w``); or a list
of field names. Every dataset also holds ``t``, ``valid``, ``rollout_index``
and ``gait`` (N,) ``'<U5'`` ("crawl" or "trot"); the manifest lists its keys.
"""

import dataclasses
from collections.abc import Callable, Iterator, Sequence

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


def simulate_chunks(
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
