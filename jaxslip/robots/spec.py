"""Robot spec files (SPEC §13): find, read and check one; ``load`` the robot it names.

A spec is a TOML (or JSON) file::

    name = "go1"
    mjcf = "go1.xml"          # relative to the spec file
    trunk = "trunk"           # the body with the free joint (frame B)
    ground = "ground"         # the ground plane geom (added if absent)
    [legs.LF]                 # also RF, LH, RH: jaxslip's legs
    joints = ["FL_hip_joint", "FL_thigh_joint", "FL_calf_joint"]
    foot = "FL_foot"          # site at the foot sphere's centre
    foot_geom = "FL_foot"     # optional: the sphere geom (default: the site's name)
    # no foot site in the MJCF: leave out foot and give foot_geom = "FL_foot" (the
    # site is derived at the sphere's centre) or foot_body = "FL_foot" (see ``mjcf._feet``)
    nominal = [0.0, 0.9, -1.8]
    [defaults]                # optional overrides of ``Defaults`` fields
    kp_joint = 30.0
    [physics]                 # optional: solver options (defaults: ``mjcf.PHYSICS``)
    timestep = 0.001

``read_spec`` checks every field before any MuJoCo work; ``load`` (a shipped
robot's name or a spec path) builds the ``Robot`` with ``jaxslip.robots.mjcf``
and caches it.
"""

import dataclasses
import functools
import json
import math
import os
import pathlib
import tomllib

from jaxslip import schema
from jaxslip.errors import InputError
from jaxslip.robots.build import build
from jaxslip.robots.defaults import _DEFAULT_RULES, _PAIRS, Defaults, _is_number
from jaxslip.robots.mjcf import PHYSICS
from jaxslip.robots.robot import Robot

#: The folder of the shipped robots, one sub-folder with a ``robot.toml`` each.
SHIPPED_DIR = pathlib.Path(__file__).resolve().parent
SPEC_NAME = "robot.toml"
_SPEC_FIELDS = ("name", "mjcf", "trunk", "ground", "legs", "defaults", "physics")
_LEG_FIELDS = ("joints", "foot", "foot_geom", "foot_body", "nominal")
#: Largest plausible physics timestep [s] (jaxslip's robots run at 0.001 s).
MAX_TIMESTEP_S = 0.01
#: The values of ``[physics]``'s named options (case-insensitive; ``mjcf._physics_changes``).
_PHYSICS_CHOICES = {
    "cone": ("pyramidal", "elliptic"),
    "integrator": ("euler", "rk4", "implicit", "implicitfast"),
    "solver": ("newton", "cg", "pgs"),
}
_STRINGS = {"name": "a name (string)", "mjcf": "a file path (string)",
            "trunk": "a body name (string)", "ground": "a geom name (string)"}  # fmt: skip
_LEG_STRINGS = {"foot": "a site name (string)", "foot_geom": "a geom name (string)",
                "foot_body": "a body name (string)"}  # fmt: skip


def shipped() -> tuple[str, ...]:
    """Names of the robots shipped with jaxslip (folders under ``jaxslip/robots``)."""
    return tuple(sorted(p.parent.name for p in SHIPPED_DIR.glob(f"*/{SPEC_NAME}")))


def spec_path(name_or_path: str | os.PathLike) -> pathlib.Path:
    """The spec file of a shipped robot's name, or the given spec path.

    Raises:
      InputError: neither a shipped robot nor an existing file.
    """
    text = os.fspath(name_or_path)
    path = pathlib.Path(text)
    if path.is_file():
        return path
    if path.is_dir() and (path / SPEC_NAME).is_file():
        return path / SPEC_NAME
    if "/" not in text and (SHIPPED_DIR / text / SPEC_NAME).is_file():
        return SHIPPED_DIR / text / SPEC_NAME
    raise InputError(text, None, f"not a robot spec file nor a shipped robot "
                     f"(shipped: {', '.join(shipped())})")  # fmt: skip


def read_spec(path: str | os.PathLike) -> dict:
    """Reads and checks a robot spec file (TOML, or JSON by its suffix).

    Every field is checked for its type, sign or range and finiteness here,
    before any MuJoCo work (``_check_spec``): names are non-empty strings, the
    MJCF a file beside the spec, the nominal pose 3 finite angles per leg, each
    ``[defaults]`` override a finite number (or a [low, high] pair) of its
    ``_DEFAULT_RULES`` range, each ``[physics]`` option of its range
    (``_check_physics``; timestep 0 < dt <= ``MAX_TIMESTEP_S``); unknown keys are
    refused.

    Raises:
      InputError: unreadable file or a missing / malformed field, naming it,
        its value and what is expected.
    """
    path = pathlib.Path(path)
    source = os.fspath(path)
    try:
        raw = path.read_bytes()
        spec = json.loads(raw) if path.suffix.lower() == ".json" else tomllib.loads(raw.decode())
    except OSError as err:
        raise InputError(source, None, f"cannot read robot spec: {err.strerror or err}") from None
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(source, None, f"not a valid spec file: {err}") from None
    if not isinstance(spec, dict):
        raise InputError(source, None, f"expected a table / JSON object, got {_show(spec)}")
    _check_spec(spec, source, path.parent)
    return spec


def _show(value) -> str:
    """A spec value as its file would spell it: ``-0.001``, ``"x.xml"``, ``true``, ``[1, 2]``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, float):
        return repr(float(value))
    if isinstance(value, int):
        return str(int(value))
    if isinstance(value, list | tuple):
        return "[" + ", ".join(map(_show, value)) + "]"
    if isinstance(value, dict):
        return "a table"
    if value is None:
        return "null"
    return repr(value)


def _bad(source: str, field: str, expected: str, value) -> InputError:
    return InputError(source, field, f"expected {expected}, got {_show(value)}")


def _string(source: str, field: str, value, expected: str) -> None:
    if not isinstance(value, str) or not value.strip():
        raise _bad(source, field, f"{expected[:-1]}, non-empty)", value)


def _table(source: str, field: str, value, expected: str = "a table") -> dict:
    if not isinstance(value, dict):
        raise _bad(source, field, expected, value)
    return value


def _check_spec(spec: dict, source: str, folder: pathlib.Path) -> None:
    """Checks a spec's every field (``read_spec``), filling in its defaults as before.

    Raises:
      InputError: the first field that is missing, unknown or malformed.
    """
    for key in spec:
        if key not in _SPEC_FIELDS:
            raise InputError(source, key, f"unknown field (known: {', '.join(_SPEC_FIELDS)})")
    for key in ("name", "mjcf", "trunk"):
        if key not in spec:
            raise InputError(source, key, f"missing: expected {_STRINGS[key]}")
    spec.setdefault("ground", "ground")
    for key, expected in _STRINGS.items():
        _string(source, key, spec[key], expected)
    mjcf = folder / spec["mjcf"]
    if not mjcf.is_file():
        raise InputError(source, "mjcf", f"no file {_show(os.fspath(mjcf))} (expected an MJCF "
                         "file, its path relative to the spec's folder)")  # fmt: skip
    if "legs" not in spec:
        raise InputError(source, "legs", "missing: expected a table per leg LF, RF, LH, RH")
    legs = _table(source, "legs", spec["legs"], "a table per leg LF, RF, LH, RH")
    for leg in legs:
        if leg not in schema.LEGS:
            raise InputError(source, f"legs.{leg}", f"unknown leg (jaxslip's legs: "
                             f"{', '.join(schema.LEGS)})")  # fmt: skip
    named = {}  # (kind, name) -> the field that named it first
    for leg in schema.LEGS:
        where = f"legs.{leg}"
        if leg not in legs:
            raise InputError(source, where, "missing: expected a table (joints, foot, nominal)")
        entry = _table(source, where, legs[leg], "a table (joints, foot, nominal)")
        for key in entry:
            if key not in _LEG_FIELDS:
                raise InputError(source, f"{where}.{key}", f"unknown field (known: "
                                 f"{', '.join(_LEG_FIELDS)})")  # fmt: skip
        _check_leg(entry, source, where, named)
    for table in ("defaults", "physics"):
        _table(source, table, spec.setdefault(table, {}))
    fields = [f.name for f in dataclasses.fields(Defaults)]
    for key, value in spec["defaults"].items():
        if key not in fields:
            raise InputError(source, f"defaults.{key}", "unknown default (known: the "
                             "fields of jaxslip.robots.Defaults, listed by `jaxslip robot "
                             "check`)")  # fmt: skip
        _check_default(source, key, value)
    for key, value in spec["physics"].items():
        if key not in PHYSICS:
            raise InputError(source, f"physics.{key}", f"unknown option (known: "
                             f"{', '.join(PHYSICS)})")  # fmt: skip
        _check_physics(source, key, value)


def _three(entry: dict, key: str, expected: str, source: str, where: str) -> list:
    """A leg's list of three (``joints``, ``nominal``): there, a list, of length 3."""
    if key not in entry:
        raise InputError(source, f"{where}.{key}", f"missing: expected {expected}")
    value = entry[key]
    if not (isinstance(value, list) and len(value) == 3):
        raise _bad(source, f"{where}.{key}", f"a list of {expected}", value)
    return value


def _check_leg(entry: dict, source: str, where: str, named: dict) -> None:
    """Checks a ``[legs.<leg>]`` table; ``named`` collects the names the legs gave so far."""
    joints = _three(entry, "joints", "3 joint names (hip abduction, hip flexion, knee)",
                    source, where)  # fmt: skip
    for k, j in enumerate(joints):
        _string(source, f"{where}.joints[{k}]", j, "a joint name (string)")
    for key, expected in _LEG_STRINGS.items():
        if key in entry:
            _string(source, f"{where}.{key}", entry[key], expected)
    if "foot" in entry and "foot_body" in entry:
        raise InputError(source, f"{where}.foot_body", "give either foot (a site) or "
                         "foot_body (a site derived on that body), not both")  # fmt: skip
    if "foot" in entry:
        entry.setdefault("foot_geom", entry["foot"])
    # no foot, foot_geom nor foot_body: prepare_mjcf says what to add (it sees the MJCF)
    names = [(f"{where}.joints[{k}]", "joint", j) for k, j in enumerate(joints)]
    names += [(f"{where}.{key}", key, entry[key]) for key in _LEG_STRINGS if key in entry]
    for field, kind, name in names:
        first = named.setdefault((kind, name), field)
        if first != field:
            raise InputError(source, field, f"{_show(name)} is named by {first} already: "
                             "expected a name of its own")  # fmt: skip
    nominal = _three(entry, "nominal", "3 joint angles [rad], finite numbers with |angle| "
                     "<= 2 pi", source, where)  # fmt: skip
    for k, q in enumerate(nominal):
        if not (_is_number(q) and abs(q) <= 2 * math.pi):
            raise _bad(source, f"{where}.nominal[{k}]", "a joint angle [rad], a finite number "
                       "with |angle| <= 2 pi", q)  # fmt: skip


def _check_default(source: str, key: str, value) -> None:
    """Checks one ``[defaults]`` override against its ``_DEFAULT_RULES`` rule."""
    ok, what = _DEFAULT_RULES[key]
    field = f"defaults.{key}"
    if key in _PAIRS:
        expected = " ".join(f"[low, high], finite numbers {what} with low <= high".split())
        if not (isinstance(value, list) and len(value) == 2):
            raise _bad(source, field, expected, value)
        for k, x in enumerate(value):
            if not (_is_number(x) and ok(x)):
                raise _bad(source, f"{field}[{k}]", f"a finite number {what}".rstrip(), x)
        if value[0] > value[1]:
            raise _bad(source, field, expected, value)
    elif not (_is_number(value) and ok(value)):
        raise _bad(source, field, f"a finite number {what}".rstrip(), value)


def _check_physics(source: str, key: str, value) -> None:
    """Checks one ``[physics]`` option (``PHYSICS``'s keys)."""
    field = f"physics.{key}"
    if key == "timestep":
        if not (_is_number(value) and 0 < value <= MAX_TIMESTEP_S):
            raise _bad(source, field, f"a timestep [s], a finite number with 0 < timestep <= "
                       f"{MAX_TIMESTEP_S:g}", value)  # fmt: skip
    elif key in _PHYSICS_CHOICES:
        choices = _PHYSICS_CHOICES[key]
        if not (isinstance(value, str) and value.lower() in choices):
            raise _bad(source, field, f"one of {', '.join(map(json.dumps, choices))}", value)
    elif key in ("iterations", "ls_iterations"):
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
            raise _bad(source, field, "a whole number >= 1", value)
    elif key == "impratio":
        if not (_is_number(value) and value > 0):
            raise _bad(source, field, "a finite number > 0", value)
    else:
        raise AssertionError(key)  # every PHYSICS option has its rule here


def load(name_or_path: str | os.PathLike) -> Robot:
    """The robot of a shipped name (``hyq``, ``go1``) or of a spec file / folder (cached).

    Raises:
      InputError: a bad spec or an MJCF that does not match it, naming the field.
    """
    return from_spec(spec_path(name_or_path))


@functools.cache
def _from_spec(path: str, mtime_ns: int) -> Robot:
    del mtime_ns  # part of the cache key only
    return build(read_spec(path), path)


def from_spec(path: str | os.PathLike) -> Robot:
    """The robot of a spec file (cached per file and modification time)."""
    path = os.path.abspath(os.fspath(path))
    try:
        mtime = os.stat(path).st_mtime_ns
    except OSError as err:
        raise InputError(path, None, f"cannot read robot spec: {err.strerror or err}") from None
    return _from_spec(path, mtime)


__all__ = ["SHIPPED_DIR", "from_spec", "load", "read_spec", "shipped", "spec_path"]
