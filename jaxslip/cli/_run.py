"""What several commands do around their work.

Joining a job of several processes, saying each process's share, progress bars,
and the rollouts that ``--data`` or ``--simulate`` name.
"""

import argparse
import contextlib
import os
import sys
import threading

from jaxslip.cli._args import check_physics, randomization_of
from jaxslip.errors import InputError

#: exit status of a user error (bad input: one line on stderr, never a traceback)
EXIT_USER_ERROR = 2


def join_job(args: argparse.Namespace) -> tuple[int, int]:
    """Joins the job of several processes the flags (or the launcher) ask for, before any JAX work.

    Returns:
      (process index, process count); (0, 1) for one process.
    """
    from jaxslip import sharding

    wait_s = getattr(args, "wait_s", None) or sharding.JOIN_TIMEOUT_S
    if not (args.coordinator and args.num_processes and args.num_processes > 1):
        return sharding.initialize(args.coordinator, args.num_processes, args.process_id)
    sharding.check_processes(args.coordinator, args.num_processes, args.process_id)
    print(
        f"process {args.process_id} of {args.num_processes}: joining the job at "
        f"{args.coordinator} (waiting up to {wait_s:g} s for every process)",
        flush=True,
    )
    message = sharding.join_timeout_message(args.coordinator, args.num_processes,
                                            args.process_id, wait_s)  # fmt: skip

    def give_up():  # before JAX's own timeout, which aborts the process with a stack trace
        print(f"jaxslip {args.command}: error: {message}", file=sys.stderr, flush=True)
        os._exit(EXIT_USER_ERROR)

    watchdog = threading.Timer(wait_s, give_up)
    watchdog.daemon = True
    watchdog.start()
    try:
        return sharding.initialize(args.coordinator, args.num_processes, args.process_id,
                                   wait_s + 60.0)  # fmt: skip
    finally:
        watchdog.cancel()


def say(process: tuple[int, int], text: str) -> None:
    """One line about this process's share of a job of several processes (nothing alone)."""
    if process[1] > 1:
        print(f"process {process[0]} of {process[1]}: {text}", flush=True)


def ranges(pairs) -> str:
    """``[(0, 2), (4, 6)]`` as ``0-1, 4-5`` (half-open ranges, shown inclusive)."""
    return ", ".join(f"{a}-{b - 1}" if b - a > 1 else f"{a}" for a, b in pairs) or "none"


def say_chunks(process, rollouts: int, batch: int, option: str, folder: str) -> None:
    """Prints which chunks and rollouts this process of a job simulates (nothing alone)."""
    from jaxslip import generate

    share = generate.chunk_share(rollouts, batch, *process)
    chunks = ", ".join(str(c) for c, _, _ in share) or "none"
    rows = ranges([(a, b) for _, a, b in share])
    say(process, f"simulates chunks {chunks} (rollouts {rows} of {rollouts}) into {folder} "
         f"({option}); process 0 writes the manifest when every chunk exists")  # fmt: skip


def say_rows(process, devices, what: str, output: str) -> None:
    """Prints how a job of several processes splits the rollout axis (nothing alone)."""
    if process[1] == 1:
        return
    from jaxslip import sharding

    mesh = sharding.job_mesh(devices)
    mine = sum(d.process_index == process[0] for d in mesh.devices.flat)
    say(process, f"{what} the job's {mesh.devices.size} devices ({mine} here: block "
         f"{process[0] + 1} of {process[1]} of each padded rollout axis); process 0 writes the "
         f"{output}")  # fmt: skip


def format_params(params: dict) -> str:
    """A config's ``params`` in one line (4 significant digits)."""

    def fmt(v):
        if v is None:
            return "none"
        if isinstance(v, list):
            return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
        return f"{v:.4g}"

    return ", ".join(f"{k} {fmt(v)}" for k, v in params.items())


def sim_job(args: argparse.Namespace, scenario: str, seconds: float, seed: int, batch: int,
             **settings):  # fmt: skip
    """The ``generate.SimJob`` of a command's simulation flags (bad values: exit 2)."""
    from jaxslip import generate, robots
    from jaxslip.model import randomize

    randomization = randomization_of(args)
    robot = robots.load(args.robot)
    randomize.check_rate(randomization, robot.timestep_s)
    return generate.SimJob.make(
        scenario, args.rollouts, seconds, seed, batch=min(batch, args.rollouts),
        record=args.record, robot=robot, physics=args.physics, randomization=randomization,
        deterministic=args.deterministic, compress=args.compress, **settings,
    )  # fmt: skip


def data_source(args: argparse.Namespace, process: tuple[int, int] = (0, 1)):
    """What ``--data`` / ``--simulate`` name: the dataset folder, or the rollouts simulated."""
    return args.data if args.simulate is None else simulate_in_process(args, process)


def simulate_in_process(args: argparse.Namespace, process: tuple[int, int] = (0, 1)):
    """``--simulate``: the rollouts in memory (``--save-data``: also on disk).

    Several processes: each simulates its chunks into ``--save-data`` (needed:
    shared storage), then every process reads the whole dataset from it.
    """
    from jaxslip import data, generate, on_device
    from jaxslip.model import physics, scenarios

    check_physics(args, devices=False)
    sim_devices = physics.feeding_devices(args.physics, getattr(args, "devices", None))
    if process[1] > 1 and args.save_data is None:
        raise InputError("--save-data", None, f"{process[1]} processes simulate into one dataset "
                         "folder on storage they all see; name it (--save-data DIR)")  # fmt: skip
    seconds = args.seconds or scenarios.DEFAULT_SECONDS[args.simulate]
    job = sim_job(args, args.simulate, seconds, args.sim_seed, args.sim_batch)
    if on_device.Simulation.on_device(job, args.save_data, process[1]):
        # simulated when the stage reads it, each chunk reduced on the device
        return on_device.Simulation(job, StepBar(f"simulate {job.robot.name} {job.scenario}"),
                                    sim_devices)  # fmt: skip
    say_chunks(process, job.rollouts, job.batch, "--save-data", args.save_data)
    with progress_bar(f"simulate {job.robot.name} {job.scenario}") as progress:
        wait_s = getattr(args, "wait_s", data.WAIT_S)
        return generate.simulate_job(job, args.save_data, progress, sim_devices, wait_s)


class StepBar:
    """A ``generate.Simulation``'s ``on_progress(done, total)``: a tqdm bar of steps.

    Opened on first use (the simulation runs when a stage reads it), closed when done.
    """

    def __init__(self, desc: str):
        self.desc, self.bar = desc, None

    def __call__(self, done: int, total: int) -> None:
        from tqdm import tqdm

        if self.bar is None:
            self.bar = tqdm(unit="step", unit_scale=True, desc=self.desc, total=total)
        self.bar.update(done - self.bar.n)
        if done >= total:
            self.bar.close()


@contextlib.contextmanager
def progress_bar(desc: str):
    """A tqdm bar of simulated steps; yields the ``on_progress(done, total)`` callback."""
    from tqdm import tqdm

    with tqdm(unit="step", unit_scale=True, desc=desc) as bar:

        def progress(done, total):
            bar.total = total
            bar.update(done - bar.n)

        yield progress
