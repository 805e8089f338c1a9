"""The SPEC §12 detector config: its schema, validation, loading and saving.

``load_config`` / ``validate_config`` / ``save_config``: the JSON config (schema 2:
``detector``, its ``params``, ``contact_f_min``, ``provenance`` and, since SPEC §13,
``robot``: the robot's name, digest, joint names and kinematic chain, so that
joint-level logs are turned into foot level and contact is estimated from torques
without MuJoCo). A schema-1 file (SPEC §10) still loads, as the thesis detector.
Every field is checked (presence, type, range, 4 values per leg); unknown fields,
detectors and schema versions are rejected. Problems raise ``InputError`` naming the
file and field. Configs are written as schema 2. ``make_config`` builds a validated
``Config`` from a detector's parameters (the tuner's output).

``jaxslip.detect.runtime`` runs a ``Config`` (batch and streaming).
"""

import json
import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from jaxslip import configs, files
from jaxslip.detect import core, registry, thesis
from jaxslip.errors import InputError
from jaxslip.robots import robot as robot_mod

__all__ = [
    "SCHEMA_VERSION",
    "SCHEMA_VERSIONS",
    "Config",
    "contact_to_json",
    "load_config",
    "make_config",
    "save_config",
    "validate_config",
]

SCHEMA_VERSION = 2
SCHEMA_VERSIONS = (1, 2)
_FIELDS = ("schema_version", "detector", "params", "contact_f_min", "contact", "provenance",
           "robot")  # fmt: skip
_FIELDS_V1 = ("schema_version", *(p.name for p in thesis.FIELDS), "contact_f_min", "provenance")
_FLOAT_MAX = float(np.finfo(np.float64).max)


@dataclass(frozen=True)
class Config:
    """A validated detector config (SPEC §12, schema version 2).

    Attributes:
      detector: the registered detector's name.
      params: that detector's parameter pytree (float64 numpy values).
      contact_f_min: GRF threshold [N] when contact is estimated from torques, > 0.
      provenance: free-form record (data, seed, metrics, versions).
      robot: the robot it was tuned for (a runtime ``jaxslip.robots.Robot``: name,
        digest, joint names, chain); None for a config written before robots
        were recorded (then the caller chooses the robot).
      contact: the dynamic contact estimate's ``model.contact.ContactParams``
        (SPEC §3: full leg dynamics, foot height, hysteresis), or None: the
        quasi-static ||F|| > ``contact_f_min`` of configs before 2026-12-23.
    """

    detector: str
    params: Any
    contact_f_min: float
    provenance: dict = field(default_factory=dict)
    robot: Any = None
    contact: Any = None

    @property
    def contact_model(self):
        """What the contact estimate takes: the ``ContactParams``, or F_min [N] (quasi-static)."""
        return self.contact if self.contact is not None else self.contact_f_min

    @property
    def det(self) -> core.Detector:
        """The ``core.Detector`` this config is for."""
        return registry.get(self.detector)

    def to_json(self) -> dict[str, Any]:
        """The config as the SPEC §12 JSON object (schema version 2)."""
        obj = {
            "schema_version": SCHEMA_VERSION,
            "detector": self.detector,
            "params": core.as_floats(self.det, self.params),
            "contact_f_min": self.contact_f_min,
            "provenance": self.provenance,
        }
        if self.contact is not None:
            obj["contact"] = contact_to_json(self.contact)
        if self.robot is not None:
            obj["robot"] = self.robot.to_config()
        return obj


def contact_to_json(params) -> dict[str, float]:
    """A ``ContactParams`` as the config's ``contact`` object."""
    return {k: float(v) for k, v in params._asdict().items()}


def _contact_from_json(obj: Any, source: str, robot):
    """The config's ``contact`` object as ``ContactParams`` (every field checked)."""
    from jaxslip.model.contact import CONTACT_FIELDS, ContactParams

    if not isinstance(obj, dict):
        raise InputError(source, "contact", "must be a JSON object")
    for key in obj:
        if key not in CONTACT_FIELDS:
            raise InputError(source, f"contact.{key}", "unknown field")
    values = {}
    for key in CONTACT_FIELDS:
        if key not in obj:
            raise InputError(source, f"contact.{key}", "missing")
        low = 1.0 if key == "planned_gain" else 0.0
        p = core.Param(key, "", 1.0, low=low, low_open=key != "planned_gain")
        values[key] = core._number(obj[key], source, f"contact.{key}", p)
    if values["f_off_n"] > values["f_on_n"]:
        raise InputError(source, "contact.f_off_n", f"must be <= contact.f_on_n "
                         f"({values['f_on_n']:g}), got {values['f_off_n']:g}")  # fmt: skip
    if robot is None or not np.all(np.isfinite(robot.joint_damping)):
        raise InputError(
            source, "robot.joints",
            "missing: the dynamic contact estimate (contact) needs the robot's joint terms",
        )  # fmt: skip
    return ContactParams(**values)


def make_config(
    det: core.Detector,
    params,
    contact_f_min: float,
    provenance: dict | None = None,
    robot=None,
) -> Config:
    """A validated ``Config`` of ``det`` with ``params`` (arrays or floats), for ``robot``.

    Raises:
      InputError: a value the runtime would not accept (e.g. a calibrated
        threshold that is not finite because a leg never touched the ground).
    """
    from jaxslip.model.contact import ContactParams

    contact = contact_f_min if isinstance(contact_f_min, ContactParams) else None
    obj = {
        "schema_version": SCHEMA_VERSION,
        "detector": det.name,
        "params": core.as_floats(det, params),
        "contact_f_min": float(contact.f_on_n if contact is not None else contact_f_min),
        "provenance": provenance or {},
    }
    if contact is not None:
        obj["contact"] = contact_to_json(contact)
    if robot is not None:
        obj["robot"] = robot.to_config()
    return validate_config(obj, f"{det.name} config")


def _check_fields(obj: dict, allowed, source: str) -> None:
    for key in obj:
        if key not in allowed:
            raise InputError(source, key, "unknown field")


def _check_numbers(obj: Any, source: str) -> None:
    """Refuses a NaN, an infinity or an integer beyond float64 anywhere in a config.

    Python's ``json`` reads ``NaN``, ``Infinity`` and ``1e999`` (as inf), which standard
    JSON has not (``save_config`` could not write them back), and integers of any size,
    which ``float`` cannot convert beyond ~1.8e308 (OverflowError).

    Raises:
      InputError: naming ``source`` and the field (``params.threshold_mps[0]``).
    """
    todo = [(None, obj)]  # iterative: a deeply nested config must not overflow the stack
    while todo:
        where, value = todo.pop()
        if isinstance(value, dict):  # reversed: the first bad value in the file is named
            todo.extend(reversed([(f"{where}.{k}" if where else str(k), v)
                                  for k, v in value.items()]))  # fmt: skip
        elif isinstance(value, list | tuple):
            todo.extend(reversed([(f"{where}[{i}]", v) for i, v in enumerate(value)]))
        elif isinstance(value, float | np.floating) and not math.isfinite(value):
            raise InputError(source, where, f"must be finite, got {float(value):g}")
        elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > _FLOAT_MAX:
            raise InputError(
                source,
                where,
                "must be a number within float64's range (about "
                f"1.8e308), got one of {len(format(value, 'x')) * 1.204:.0f} digits",
            )


def _common(obj: dict, source: str) -> tuple[float, dict]:
    p = core.Param("contact_f_min", "", 50.0, low=0.0)
    if "contact_f_min" not in obj:
        raise InputError(source, "contact_f_min", "missing")
    f_min = core._number(obj["contact_f_min"], source, "contact_f_min", p)
    if "provenance" not in obj:
        raise InputError(source, "provenance", "missing")
    if not isinstance(obj["provenance"], dict):
        raise InputError(source, "provenance", "must be a JSON object")
    return f_min, dict(obj["provenance"])


def validate_config(obj: Any, source: str = "config") -> Config:
    """Validates a parsed config object (schema 2, or schema 1 as the thesis detector).

    Args:
      obj: the parsed JSON value.
      source: the file name, for error messages.

    Returns:
      The ``Config``.

    Raises:
      InputError: naming ``source`` and the offending field.
    """
    if not isinstance(obj, dict):
        raise InputError(source, None, "config must be a JSON object")
    _check_numbers(obj, source)
    if "schema_version" not in obj:
        raise InputError(source, "schema_version", "missing")
    version = obj["schema_version"]
    if isinstance(version, bool) or not isinstance(version, int) or version not in SCHEMA_VERSIONS:
        raise InputError(
            source, "schema_version", f"unknown version {version!r} (this jaxslip reads 1 and 2)"
        )
    if version == 1:  # SPEC §10: the thesis detector's fields at top level
        _check_fields(obj, _FIELDS_V1, source)
        names = [p.name for p in thesis.FIELDS]
        params = core.params_from_json(
            thesis.DETECTOR, {k: obj[k] for k in names if k in obj}, source, prefix=None
        )
        return Config("thesis", params, *_common(obj, source))
    _check_fields(obj, _FIELDS, source)
    if "detector" not in obj:
        raise InputError(source, "detector", "missing")
    det = registry.get(obj["detector"], source, "detector")
    if "params" not in obj:
        raise InputError(source, "params", "missing")
    params = core.params_from_json(det, obj["params"], source)
    robot = robot_mod.from_config(obj["robot"], source) if "robot" in obj else None
    contact = _contact_from_json(obj["contact"], source, robot) if "contact" in obj else None
    return Config(det.name, params, *_common(obj, source), robot, contact)


def load_config(path: str | os.PathLike) -> Config:
    """Reads and validates a config file (SPEC §12; schema 1 files load as thesis).

    Args:
      path: a config file, or the name of a shipped config (``jaxslip.configs``:
        ``jaxslip.configs.shipped()``; an existing file of that name wins).

    Raises:
      InputError: neither a file nor a shipped config (naming the shipped ones),
        unreadable file, invalid JSON, or an invalid field.
    """
    path = configs.resolve(path)
    try:
        with open(path, encoding="utf-8") as f:
            obj = json.load(f)
    except OSError as err:
        raise InputError(str(path), None, f"cannot read config: {err.strerror or err}") from None
    except ValueError as err:  # JSONDecodeError, UnicodeDecodeError, an int of > 4300 digits
        raise InputError(str(path), None, f"not valid JSON: {err}") from None
    except RecursionError:
        raise InputError(str(path), None, "not valid JSON: nested too deeply") from None
    return validate_config(obj, str(path))


def save_config(config: Config, path: str | os.PathLike) -> None:
    """Validates ``config`` and writes it as schema-2 JSON, atomically."""
    obj = config.to_json()
    validate_config(obj, os.fspath(path))
    text = json.dumps(obj, indent=2, allow_nan=False) + "\n"
    files.atomic_write_bytes(path, lambda f: f.write(text.encode("utf-8")))
