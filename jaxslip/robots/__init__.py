"""Robots as values (SPEC §13): ``Robot``, read from an MJCF and a small spec file.

One folder per shipped robot (``hyq/``, ``go1/``), each with its MJCF, licence and
``robot.toml``; a user's robot is a spec file of the same form (README "Your
robot"). ``load(name_or_path)`` returns the cached ``Robot``; ``DEFAULT`` is the
robot every command uses unless told otherwise.
"""

from jaxslip.robots.robot import (
    Chain,
    Defaults,
    Robot,
    derive_defaults,
    from_config,
    load,
    read_spec,
    shipped,
)

#: The robot of every command and function that is not given one.
DEFAULT = "hyq"

__all__ = [
    "DEFAULT",
    "Chain",
    "Defaults",
    "Robot",
    "derive_defaults",
    "from_config",
    "load",
    "read_spec",
    "shipped",
]
