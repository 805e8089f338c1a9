"""Command line: ``jaxslip <command> ...``.

The only package that parses arguments, prints and exits. One module per command
family registers its commands (``register(sub)``) and holds them (``_cmd_<name>(args)``):
``simulate`` (demo, simulate, merge), ``detect`` (detect, export), ``tune`` (tune,
evaluate, sweep) and ``robot`` (robot check); ``_args`` holds the flags several
commands share, ``_run`` what they do around their work (several processes,
progress, ``--data`` / ``--simulate``). Every module imports JAX, MuJoCo and the
detectors inside the function that needs them, so ``jaxslip --help`` stays fast.
Library errors of type ``InputError`` become one line on stderr and exit status 2.
"""

import argparse
import sys

from jaxslip import __version__, compile_cache
from jaxslip.cli import detect, robot, simulate, tune
from jaxslip.cli._run import EXIT_USER_ERROR
from jaxslip.cli.tune import tuner_config
from jaxslip.errors import InputError

#: Packages a command may need that a lean install (e.g. a robot's runtime venv,
#: ``pip install --no-deps``) can lack, and how to get them: exit 2, not a traceback.
OPTIONAL_PACKAGES = {
    "mujoco": "pip install 'mujoco>=3.3,<4' 'mujoco-mjx>=3.3,<4' (simulation, robot specs, "
    "and configs that record no robot's chain)",
    "warp": "pip install jaxslip[warp] (--physics warp)",
    "rosbags": "pip install jaxslip[ros] (ROS bag logs)",
    "jax": "pip install jaxslip",
    "optax": "pip install jaxslip",
    "matplotlib": "pip install jaxslip",
    "tqdm": "pip install jaxslip",
}

__all__ = ["EXIT_USER_ERROR", "OPTIONAL_PACKAGES", "main", "tuner_config"]


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxslip", description="Slip detection for quadruped robots (MuJoCo MJX, JAX)."
    )
    parser.add_argument("--version", action="version", version=f"jaxslip {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for family in (simulate, detect, tune, robot):
        family.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``jaxslip`` console script."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    compile_cache.enable()  # JAXSLIP_CACHE_DIR; before the first compile
    try:
        if getattr(args, "deterministic", False):  # before JAX starts its backends
            from jaxslip.model import physics

            physics.set_deterministic(args.physics)
        return int(args.func(args) or 0)
    except InputError as err:
        print(f"jaxslip {args.command}: error: {err}", file=sys.stderr)
        return EXIT_USER_ERROR
    except ModuleNotFoundError as err:
        package = (err.name or "").split(".")[0]
        if package not in OPTIONAL_PACKAGES:
            raise
        print(
            f"jaxslip {args.command}: error: this needs the Python package {package!r}, "
            f"which is not installed here: {OPTIONAL_PACKAGES[package]}",
            file=sys.stderr,
        )
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print(f"jaxslip {args.command}: interrupted", file=sys.stderr)
        return 130
