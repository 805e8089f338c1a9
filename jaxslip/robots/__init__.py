"""Robots as values (SPEC §13): ``Robot``, read from an MJCF and a small spec file.

One folder per shipped robot (``hyq/``, ``go1/``), each with its MJCF, licence and
``robot.toml``; a user's robot is a spec file of the same form (README "Your
robot"). ``load(name_or_path)`` returns the cached ``Robot``; ``DEFAULT`` is the
robot every command uses unless told otherwise.

Modules, each importing only those after it (``Robot.mj_model`` reaches ``mjcf``
when called): ``spec`` (find, read and check a spec file; ``load``) -> ``build`` (a
``Robot`` from a checked spec) -> ``mjcf`` (the spec's MJCF prepared for jaxslip)
-> ``robot`` (``Robot``, ``Chain``, a robot from a config: the runtime's side) ->
``defaults`` (``Defaults`` and their formula). Only ``build`` and ``mjcf`` use
MuJoCo, imported inside the functions that need it: importing this package loads
none (``tests/test_boundaries.py``).
"""

from jaxslip.robots.defaults import Defaults, derive_defaults
from jaxslip.robots.robot import Chain, Robot, from_config
from jaxslip.robots.spec import load, read_spec, shipped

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
