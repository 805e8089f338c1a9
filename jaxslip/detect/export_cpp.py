"""Export of a tuned config's hard detector to C++17 (a robot's 1 kHz control loop).

``export(config, out_dir, chain)`` writes two files:

* ``jaxslip_detector.hpp``: the header-only detector (standard library only, no
  allocation per step): the template ``cpp/jaxslip_detector.hpp.in``, hand-written,
  with its one placeholder ``@EXPORTED_CONSTANTS@`` replaced by the config's constants
  (detector choice, tuned parameters, contact F_min, gravity, the legs' chain);
* ``detect_csv.cpp``: a command-line driver, copied as it is
  (``g++ -O2 -std=c++17 detect_csv.cpp -o detect_csv``; ``./detect_csv LOG.csv FLAGS.csv``
  reads a CSV log as ``jaxslip detect`` does and writes the flags).

Nothing is generated beyond formatting numbers into that block. The C++ mirrors the
Python streaming steppers (``thesis.Stream``, ``estimator.Stream`` with
``estimate.StreamingFilter``) operation for operation, so the flags are identical (SPEC
§4, §10, §11), and it adds what the Python path does in batch before streaming: foot
kinematics from the joints (SPEC §2) and contact from the torques (SPEC §3). The
parameters are the Python stepper's own (``det.stream(params).cpp_constants()``, the
fields of the detector's C++ struct ``det.cpp.params_struct`` in order), so that derived
values (RC of the cut-off, σ², θ_off = h θ_on, the filter's initial covariance) are the
stepper's doubles; every double is written with ``repr`` (shortest round-trip form), so
the constants are exact. Which detectors export, and as which C++ class, is their
registry record's ``cpp`` (``registry.exportable()``).
"""

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from jaxslip import __version__, files, schema
from jaxslip.detect import registry
from jaxslip.detect.config import Config
from jaxslip.errors import InputError
from jaxslip.robots import robot as robot_mod

__all__ = ["DRIVER", "EXPORTABLE", "HEADER", "export", "format_chain", "header_source"]

#: Detectors with a C++ implementation in the template (their registry record's ``cpp``).
EXPORTABLE = registry.exportable()
#: File names written by ``export``.
HEADER = "jaxslip_detector.hpp"
DRIVER = "detect_csv.cpp"

_TEMPLATES = Path(__file__).with_name("cpp")
_PLACEHOLDER = "@EXPORTED_CONSTANTS@"
_VERSION_PLACEHOLDER = "@JAXSLIP_VERSION@"


def _double(x) -> str:
    """A C++ double literal equal to ``x`` (``repr``: the shortest round-trip digits)."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"cannot export the non-finite value {x!r}")
    return repr(x)


def _array(x) -> str:
    """Nested C++ braces of a numpy array's doubles (innermost axis on one line)."""
    x = np.asarray(x, np.float64)
    if x.ndim == 0:
        return _double(x)
    if x.ndim == 1:
        return "{" + ", ".join(_double(e) for e in x) + "}"
    return "{" + ", ".join(_array(e) for e in x) + "}"


def _bool(b) -> str:
    return "true" if b else "false"


def _joint_skews(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K = [a]× of every joint axis and K @ K, (4, 3, 3, 3) each, as the kinematics forms them.

    ``jaxslip.model.kinematics._joint_skews`` on the given chain's axes (numpy float64),
    so that K K is numpy's product, bit for bit.
    """
    k = np.zeros(axis.shape + (3,))
    k[..., 0, 1], k[..., 0, 2] = -axis[..., 2], axis[..., 1]
    k[..., 1, 0], k[..., 1, 2] = axis[..., 2], -axis[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -axis[..., 1], axis[..., 0]
    return k, k @ k


def _check_chain(chain) -> dict[str, np.ndarray]:
    """The chain's arrays as float64, checked for shape and finiteness.

    Raises:
      InputError: a missing field, wrong shape or non-finite value (naming the field).
    """
    out = {}
    for name, shape in robot_mod.CHAIN_SHAPES.items():  # the C++ struct order too
        if not hasattr(chain, name):
            raise InputError("chain", name, "missing (a LegChain of numpy arrays is needed)")
        x = np.asarray(getattr(chain, name), np.float64)
        if x.shape != shape:
            raise InputError("chain", name, f"must have shape {shape}, got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise InputError("chain", name, "must be finite")
        out[name] = x
    return out


def format_chain(chain) -> str:
    """The ``LegChain`` aggregate initialiser of a chain (``kinematics.LegChain``-shaped).

    Args:
      chain: object with the ``LegChain`` fields as arrays (body_pos (4, 3, 3) [m],
        body_rot (4, 3, 3, 3), joint_axis (4, 3, 3), foot_pos (4, 3) [m], mass (4, 3)
        [kg], com (4, 3, 3) [m], inertia (4, 3, 3, 3) [kg m²]).

    Returns:
      C++ source: ``{/* body_pos */ {...}, ...}``.

    Raises:
      InputError: a missing field, wrong shape or non-finite value.
    """
    arrays = _check_chain(chain)
    rows = [f"      /* {name} */ {_array(x)}" for name, x in arrays.items()]
    return "{\n" + ",\n".join(rows) + "}"


def _contact_model(params, robot) -> str:
    """``ContactModel`` of the config's dynamic contact estimate (None: quasi-static)."""
    from jaxslip.model import contact

    if params is None:
        zeros = _array(np.zeros(schema.NUM_JOINTS))
        return "{false, " + "0.0, " * 9 + ", ".join([zeros] * 3) + "}"
    rc = 1.0 / (2.0 * math.pi * float(params.cutoff_hz))  # as contact._lowpass_gain
    terms = [np.nan_to_num(np.asarray(getattr(robot, f"joint_{k}"), np.float64))
             for k in robot_mod.JOINT_TERMS]  # fmt: skip
    values = [params.f_on_n, params.f_off_n, params.height_max_m, rc, params.bias_time_s,
              params.f_learn_n, params.planned_gain, contact.FRICTION_SPEED_RADPS,
              contact.STANCE_HEIGHT_TIME_S]  # fmt: skip
    return ("{true, " + ", ".join(_double(float(v)) for v in values) + ", "
            + ", ".join(_array(x) for x in terms) + "}")  # fmt: skip


def _robot_model(chain, gravity_mps2: float, f_min_n: float, contact_params=None,
                 robot=None) -> str:  # fmt: skip
    """``kRobotModel``: chain, joint skews, gravity, F_min, the GRF solve's constants, contact."""
    from jaxslip.model import contact  # the solve's singularity threshold, one place

    k, k2 = _joint_skews(_check_chain(chain)["joint_axis"])
    sqrt_eps = math.sqrt(float(np.finfo(np.float64).eps))  # contact._solve_grf's damping
    return (
        "inline constexpr RobotModel kRobotModel = {\n"
        f"    /* chain */ {format_chain(chain)},\n"
        f"    /* joint_skew */ {_array(k)},\n"
        f"    /* joint_skew2 */ {_array(k2)},\n"
        f"    /* gravity_mps2 */ {_double(gravity_mps2)},\n"
        f"    /* contact_f_min_n */ {_double(f_min_n)},\n"
        f"    /* grf_rcond */ {_double(contact.GRF_RCOND)},\n"
        f"    /* grf_sqrt_eps */ {_double(sqrt_eps)},\n"
        f"    /* contact */ {_contact_model(contact_params, robot)}}};"
    )


def _literal(x) -> str:
    """The C++ initialiser of a stepper's constant: a bool, a double or an array of doubles."""
    if isinstance(x, bool | np.bool_):
        return _bool(x)
    return _array(x)


def _params(det, stream) -> str:
    """``kParams`` of ``det``'s C++ struct from its Python stepper's ``cpp_constants()``."""
    rows = [f"    /* {name} */ {_literal(x)}" for name, x in stream.cpp_constants().items()]
    return (f"inline constexpr {det.cpp.params_struct} kParams = {{\n" + ",\n".join(rows)
            + f"}};\nusing DetectorBase = {det.cpp.detector_class};")  # fmt: skip


def _names(names: Sequence[str]) -> str:
    return "{" + ", ".join(json.dumps(n) for n in names) + "}"


def _number(value, field: str, low: float, strict: bool) -> float:
    """``value`` as a finite float above ``low`` (``strict``) or at least ``low``.

    Raises:
      InputError: naming ``field``.
    """
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    ok = ok and math.isfinite(value) and (value > low if strict else value >= low)
    if not ok:
        raise InputError("export", field, f"must be a finite number {'>' if strict else '>='} "
                         f"{low:g}, got {value!r}")  # fmt: skip
    return float(value)


def _constants_block(config, chain, gravity_mps2: float, foot_radius_m: float | None) -> str:
    """The C++ source that replaces ``@EXPORTED_CONSTANTS@`` (arguments as ``export``'s).

    Raises:
      InputError: a detector that is not exportable, an invalid chain, gravity or radius.
    """
    if config.detector not in EXPORTABLE:
        raise InputError(
            "config", "detector",
            f"detector {config.detector!r} is not exportable to C++ "
            f"(exportable: {', '.join(EXPORTABLE)})",
        )  # fmt: skip
    gravity_mps2 = _number(gravity_mps2, "gravity_mps2", 0.0, strict=True)
    if foot_radius_m is not None:
        foot_radius_m = _number(foot_radius_m, "foot_radius_m", 0.0, strict=False)
    stream = config.det.stream(config.params)  # the Python stepper the C++ mirrors
    summary = json.dumps(
        {"detector": config.detector, "params": config.to_json()["params"],
         "contact_f_min": config.contact_f_min}, allow_nan=False,
    )  # fmt: skip
    radius = "std::nullopt" if foot_radius_m is None else _double(foot_radius_m)
    return "\n".join([
        f"// config: {summary}",
        f"inline constexpr const char* kDetectorName = {json.dumps(config.detector)};",
        f"inline constexpr const char* kLegNames[kNumLegs] = {_names(schema.LEGS)};",
        f"inline constexpr const char* kJointNames[3] = {_names(schema.JOINT_ROLES)};",
        "/// Foot sphere radius [m] of the robot, for reference: the detectors use the foot",
        "/// centres as logged, as the Python detectors do (nullopt: not given at export).",
        f"inline constexpr std::optional<double> kFootRadiusM = {radius};",
        _robot_model(chain, gravity_mps2, config.contact_f_min, config.contact, config.robot),
        _params(config.det, stream),
    ])  # fmt: skip


def header_source(
    config: Config, chain, gravity_mps2: float = 9.81, foot_radius_m: float | None = None
) -> str:
    """The text of ``jaxslip_detector.hpp`` for ``config``: the template, its constants filled.

    Arguments and errors as ``export``'s.
    """
    template = (_TEMPLATES / (HEADER + ".in")).read_text(encoding="utf-8")
    if template.count(_PLACEHOLDER) != 1:
        raise RuntimeError(f"the header template must hold {_PLACEHOLDER} exactly once")
    block = _constants_block(config, chain, gravity_mps2, foot_radius_m)
    return template.replace(_VERSION_PLACEHOLDER, __version__).replace(_PLACEHOLDER, block)


def export(
    config: Config,
    out_dir: str | os.PathLike,
    chain,
    gravity_mps2: float = 9.81,
    foot_radius_m: float | None = None,
) -> tuple[Path, Path]:
    """Writes ``config``'s C++ detector: ``out_dir/jaxslip_detector.hpp`` and ``detect_csv.cpp``.

    Args:
      config: a validated ``config.Config`` of an exportable detector (``EXPORTABLE``).
      out_dir: the folder to write into (created if missing); both files are written
        atomically and replace earlier exports.
      chain: the robot's legs (``kinematics.LegChain``-shaped object of numpy arrays;
        a config's robot's ``robot.chain``), for joint-level samples and the contact
        estimate from torques.
      gravity_mps2: ||g|| [m/s²], used by the contact estimate (SPEC §3) and the
        estimator's prediction (SPEC §11); 9.81 is the value of both Python paths.
      foot_radius_m: the robot's foot radius [m], recorded in the header for reference
        (the detectors use the foot centres as logged), or None.

    Returns:
      (header path, driver path).

    Raises:
      InputError: a detector that is not exportable (naming it), an invalid chain,
        gravity or radius, or an ``out_dir`` that cannot be created.
    """
    header = header_source(config, chain, gravity_mps2, foot_radius_m)
    driver = (_TEMPLATES / DRIVER).read_bytes()
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(
            str(out), None, f"cannot create the folder: {err.strerror or err}"
        ) from None
    if not out.is_dir():
        raise InputError(str(out), None, "is not a folder")
    paths = (out / HEADER, out / DRIVER)
    files.atomic_write_bytes(paths[0], lambda f: f.write(header.encode("utf-8")))
    files.atomic_write_bytes(paths[1], lambda f: f.write(driver))
    return paths
