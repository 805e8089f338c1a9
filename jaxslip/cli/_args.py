"""The arguments several commands share: types, flag groups and their checks.

Light to import: a module here imports JAX, MuJoCo or the detectors inside the function that
needs them, so that ``jaxslip --help`` stays fast.
"""

import argparse

from jaxslip.errors import InputError


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def fraction(text: str) -> float:
    value = nonneg_float(text)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1), got {text!r}")
    return value


def positive_float(text: str) -> float:
    value = nonneg_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def nonneg_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def float_list(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected numbers separated by commas, got {text!r}"
        ) from None
    if not values or not all(v == v and abs(v) != float("inf") for v in values):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return values


def param_values(text: str) -> tuple[str, tuple[float, ...]]:
    name, sep, values = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=V1,V2,..., got {text!r}")
    return name.strip(), float_list(values)


#: ``--scenario`` / ``--simulate``: the names of ``jaxslip.model.scenarios.SCENARIOS``, and
#: ``--physics``: those of ``jaxslip.model.physics.BACKENDS``. Spelled here because those
#: tables import JAX and MuJoCo, and argparse reads a flag's choices when the parser is built
#: (every ``--help``, and a robot's runtime without MuJoCo); ``tests/test_readme.py`` holds
#: them equal to the tables.
SCENARIOS = ("crawl-one", "crawl-multi", "trot-one", "trot-multi", "random")
PHYSICS = ("mjx", "warp")


def config_help(what: str = "detector config (SPEC §12)") -> str:
    from jaxslip import configs  # light: the standard library only

    return (f"{what}: a config file, or a shipped config's name ({', '.join(configs.shipped())}: "
            "the robot's recommended detector)")  # fmt: skip


def add_robot(p: argparse.ArgumentParser, what: str = "the robot") -> None:
    from jaxslip import robots  # light: numpy and the spec reader, no JAX or MuJoCo

    p.add_argument(
        "--robot",
        metavar="NAME|SPEC",
        default=robots.DEFAULT,
        help=f"{what}: a shipped robot ({', '.join(robots.shipped())}) or a robot spec file "
        f'(README "Your robot"; default: {robots.DEFAULT})',
    )


def add_detector(p: argparse.ArgumentParser, default: str | None = "thesis") -> None:
    # validated by jaxslip.detect.registry, the one list of names (an unknown name exits 2
    # listing them); importing the registry here would load JAX for every --help
    p.add_argument(
        "--detector",
        metavar="NAME",
        default=default,
        help="a registered detector (jaxslip.detect.registry; an unknown name exits 2 listing "
        f"them; default: {default or 'the config’s, else thesis'})",
    )


def add_mismatch(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--allow-robot-mismatch",
        action="store_true",
        help="run a config tuned for one robot on data of another (refused otherwise)",
    )


def add_devices(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--devices",
        type=positive_int,
        default=None,
        metavar="N",
        help="split the rollouts over the first N local JAX devices (default: all)",
    )


def add_record(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--record",
        default="default",
        metavar="WHAT",
        help="time series to keep: 'default' (what the detectors, tuner and evaluation "
        "read), 'all' (also the raw label quantities contact_force_n and foot_vel_w, "
        "q_des, qd_des, base_pos_w) or comma-separated names",
    )
    p.add_argument(
        "--compress",
        action="store_true",
        help="store the dataset's chunks deflate-compressed (about 22 %% smaller, slower to "
        "write; readers need nothing)",
    )


def add_physics(p: argparse.ArgumentParser, what: str = "") -> None:
    p.add_argument(
        "--physics",
        choices=PHYSICS,
        default="mjx",
        help=f"{what}the physics implementation: mjx (MJX's JAX implementation, default) or "
        "warp (MuJoCo Warp; needs warp-lang: pip install jaxslip[warp]; one device)",
    )
    p.add_argument(
        "--deterministic",
        action="store_true",
        help=f"{what}the same seed gives the same rollouts bit for bit on a GPU too (XLA's "
        "deterministic ops; mjx only; recorded in the manifest; costs time on a GPU)",
    )


def add_randomize(p: argparse.ArgumentParser, what: str = "") -> None:
    from jaxslip.model import randomize

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = (
        (p.epilog or "")
        + "sim-to-real factors (--randomize, --shift; SPEC §14):\n"
        + ("\n".join("  " + line for line in randomize.describe().splitlines()))
    )
    p.add_argument(
        "--randomize",
        metavar="GROUPS|NAME=LOW:HIGH,...",
        default=None,
        help=f"{what}draw sim-to-real factors per rollout: groups "
        f"{', '.join(g for g in randomize.GROUPS if g != 'timing')} or all (their default "
        "ranges, listed below), or NAME=LOW:HIGH items (default: none, the nominal robot)",
    )
    p.add_argument(
        "--shift",
        metavar="NAME=VALUE",
        action="append",
        default=[],
        help=f"{what}fix a factor for every rollout (a test condition; repeatable), "
        "e.g. --shift mass_scale=1.15 --shift log_rate_hz=500",
    )


def add_source(p: argparse.ArgumentParser, rollouts: int) -> None:
    """--data DIR or --simulate SCENARIO, and the simulation's flags (``simulate_in_process``)."""
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", metavar="DIR", help="dataset (jaxslip simulate)")
    src.add_argument(
        "--simulate",
        choices=SCENARIOS,
        metavar="SCENARIO",
        help="simulate this scenario in this process instead of reading --data "
        "(see --rollouts, --seconds, --sim-seed, --sim-batch, --save-data)",
    )
    p.add_argument("--rollouts", type=positive_int, default=rollouts, help="--simulate: rollouts")
    p.add_argument(
        "--seconds", type=positive_float, default=None, help="--simulate: rollout length"
    )
    p.add_argument("--sim-seed", type=int, default=0, help="--simulate: dataset seed")
    p.add_argument(
        "--sim-batch", type=positive_int, default=4096, help="--simulate: rollouts at once"
    )
    p.add_argument("--save-data", metavar="DIR", help="--simulate: also write the dataset here")
    add_robot(p, "--simulate: the robot (--data: the dataset's)")
    add_record(p)
    add_physics(p, "--simulate: ")
    add_randomize(p, "--simulate: ")


def add_processes(p: argparse.ArgumentParser, wait: bool = False) -> None:
    g = p.add_argument_group(
        'several processes (one job over several hosts; README "Several hosts")',
        "give all three to every process of the job, or none: under SLURM (srun) or Open "
        "MPI (mpirun) with several tasks they are detected; else one process",
    )
    g.add_argument("--coordinator", metavar="HOST:PORT", help="address of process 0")
    g.add_argument("--num-processes", type=positive_int, metavar="N", help="processes in the job")
    g.add_argument("--process-id", type=int, metavar="K", help="this process, 0 <= K < N")
    if wait:
        g.add_argument(
            "--wait-s",
            type=positive_float,
            default=1800.0,
            metavar="S",
            help="how long a process waits for the others to join the job, and for another's "
            "next chunk, before giving up (exit 2 naming the missing processes; default "
            "%(default)g)",
        )


def randomization_of(args: argparse.Namespace):
    from jaxslip.model import randomize

    return randomize.parse(args.randomize, tuple(args.shift))


def check_physics(args: argparse.Namespace, devices: bool = True) -> None:
    """Refuses a --physics this process cannot run, before any output starts.

    That is warp without warp-lang, and (with ``devices``) warp on several devices.
    """
    from jaxslip.model import physics

    physics.check(args.physics)
    if devices:
        physics.rollout_devices(args.physics, args.devices)


def check_devices(args: argparse.Namespace) -> None:
    """Refuses a --devices count the process lacks before any output starts."""
    from jaxslip import sharding

    sharding.local_devices(args.devices)


def check_outputs(outputs, inputs=(), configs=(), robot=None) -> None:
    """The output rule (``files.check_outputs``), before any work starts.

    Args:
      outputs: ``(option, path)`` of each output file or folder.
      inputs: input files and folders (logs, datasets).
      configs: config arguments (a file, or a shipped config's name).
      robot: a ``--robot`` argument (a spec file, or a shipped robot's name), or None.
    """
    from jaxslip import configs as shipped_configs
    from jaxslip import files
    from jaxslip.robots import spec as robot_spec

    named = []
    for name in configs:
        if name is not None:
            try:
                named.append(shipped_configs.resolve(name))
            except InputError:  # reported when it is read
                pass
    if robot is not None:
        try:
            named.append(robot_spec.spec_path(robot))
        except InputError:
            pass
    files.check_outputs(outputs, [*inputs, *named])
