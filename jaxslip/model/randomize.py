"""What differs between simulation and hardware, drawn per rollout (SPEC §14, issue 22).

A ``Factor`` is one thing a real robot has that the nominal simulation lacks:
a heavier trunk, a torque lag, a late IMU, a slope. Each has a name with its
unit, a group, the nominal value (today's simulation: the factor is off), and a
default range the ``random`` scenario draws it from, uniformly, per rollout,
when its group is asked for (``--randomize robot,sensors`` or
``--randomize mass_scale=1.0:1.2``); ``--shift NAME=VALUE`` fixes it for every
rollout of a test set. A ``Randomization`` (which factors, which ranges) is
static: a factor that is not active is not in the compiled program at all, so
the default datasets are the same bit for bit as before factors existed.

Where each group acts:

* ``robot`` — the simulated robot's model, per rollout (MJX model fields,
  vmapped as mujoco_playground's ``randomize.py`` does); the detector keeps the
  nominal model (the config's chain): trunk mass and CoM offset (a payload),
  leg link masses, foot radius, joint damping and friction loss;
* ``actuators`` — between the controller's torque and the joint: a first-order
  tracking lag, a gain error, lower torque limits;
* ``sensors`` — what the robot's sensors report: the IMU's delay behind the
  encoders, accelerometer and gyro biases (fixed offsets and random walks),
  encoder quantisation;
* ``timing`` — the log's clock: its sample rate, timestamp jitter and dropped
  samples. These are per dataset, not per rollout (a dataset's rollouts share
  one time axis), so they are set with ``--shift`` only (a test set at 500 Hz)
  and ``--randomize`` refuses them; their ranges are the values worth testing;
* ``terrain`` — a slope (gravity tilted by the slope angle about a random
  horizontal axis: the ground plane stays z = 0, so the friction patches and
  the controller's ground height stay as they are).

Every draw uses the rollout's key folded with ``FACTOR_KEY_TAG``, so rollout i
depends only on (seed, i) and the randomization, and the scenario's own draws
do not move when factors are added.
"""

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxslip.errors import InputError

#: ``jax.random.fold_in`` tag of the factor draws (1: the scenario's, 2: the sensor noise's).
FACTOR_KEY_TAG = 3
GROUPS = ("robot", "actuators", "sensors", "timing", "terrain")


class Domain(NamedTuple):
    """The values a factor can take: from (``closed``) or above ``low``, below ``high``."""

    low: float = 0.0
    closed: bool = True
    high: float = math.inf

    def admits(self, value: float) -> bool:
        """Whether a factor of this domain can take ``value``."""
        above = value >= self.low if self.closed else value > self.low
        return above and value < self.high

    def __str__(self) -> str:
        """The domain as an error message states it: ``> 0``, ``in [0, 1)``."""
        if self.high == math.inf:
            return f"{'>=' if self.closed else '>'} {self.low:g}"
        return f"in {'[' if self.closed else '('}{self.low:g}, {self.high:g})"


#: Factor domains: scales and gains > 0, shares in [0, 1), the slope in [0, 45) deg, others >= 0.
POSITIVE = Domain(0.0, closed=False)
NONNEGATIVE = Domain()
SHARE = Domain(0.0, high=1.0)
SLOPE = Domain(0.0, high=45.0)


def circle_direction(key: jax.Array) -> jax.Array:
    """(2,) a horizontal unit vector, its angle ~ U(-pi, pi)."""
    a = jax.random.uniform(key, (), jnp.float32, -jnp.pi, jnp.pi)
    return jnp.stack([jnp.cos(a), jnp.sin(a)])


def sphere_direction(key: jax.Array) -> jax.Array:
    """(3,) a unit vector ~ U(sphere): a normalised standard normal draw."""
    v = jax.random.normal(key, (3,), jnp.float32)
    return v / jnp.linalg.norm(v)


class Factor(NamedTuple):
    """One randomisation factor (module docstring).

    Attributes:
      domain: the values it can take (``--randomize`` and ``--shift`` refuse others).
      direction: for a factor that acts along a random direction (a CoM offset, a
        bias, a slope), the draw of that unit vector from a key (``circle_direction``,
        ``sphere_direction``; ``draw`` records it as ``<name>_dir``); None: none.
    """

    name: str
    unit: str
    group: str
    nominal: float
    default_range: tuple[float, float]
    doc: str
    domain: Domain = NONNEGATIVE
    direction: Callable[[jax.Array], jax.Array] | None = None


FACTORS: dict[str, Factor] = {
    f.name: f
    for f in (
        Factor("mass_scale", "1", "robot", 1.0, (0.9, 1.2),
               "trunk mass x (a payload; inertia scaled with it)", POSITIVE),
        Factor("com_offset_m", "m", "robot", 0.0, (0.0, 0.04),
               "trunk CoM moved this far horizontally, random direction",
               direction=circle_direction),
        Factor("link_mass_scale", "1", "robot", 1.0, (0.9, 1.1),
               "every leg link's mass and inertia x", POSITIVE),
        Factor("foot_radius_scale", "1", "robot", 1.0, (0.85, 1.15), "foot sphere radius x",
               POSITIVE),
        Factor("joint_damping_scale", "1", "robot", 1.0, (0.5, 2.0),
               "viscous joint damping x (the controller cancels the nominal one)", POSITIVE),
        Factor("joint_friction_frac", "1", "robot", 0.0, (0.0, 0.01),
               "Coulomb joint friction (smooth), as a share of the joint's torque limit; "
               "after the torque sensors", SHARE),
        Factor("torque_lag_s", "s", "actuators", 0.0, (0.0, 0.005),
               "time constant of the joint torque's first-order lag behind the command"),
        Factor("torque_gain", "1", "actuators", 1.0, (0.9, 1.1), "delivered / commanded torque",
               POSITIVE),
        Factor("torque_limit_scale", "1", "actuators", 1.0, (0.8, 1.0), "motor torque limits x",
               POSITIVE),
        Factor("imu_delay_s", "s", "sensors", 0.0, (0.0, 0.004),
               "IMU readings (and the attitude estimate) late behind the encoders"),
        Factor("acc_bias_mps2", "m/s^2", "sensors", 0.0, (0.0, 0.2),
               "extra accelerometer bias of this norm, random direction",
               direction=sphere_direction),
        Factor("gyro_bias_radps", "rad/s", "sensors", 0.0, (0.0, 0.02),
               "extra gyro bias of this norm, random direction", direction=sphere_direction),
        Factor("acc_bias_walk", "m/s^2/sqrt(s)", "sensors", 0.0, (0.0, 0.01),
               "accelerometer bias random walk"),
        Factor("gyro_bias_walk", "rad/s/sqrt(s)", "sensors", 0.0, (0.0, 0.001),
               "gyro bias random walk"),
        Factor("encoder_resolution_rad", "rad", "sensors", 0.0, (0.0, 2 * math.pi / 2**14),
               "joint encoder quantisation step (14 bit: 3.8e-4 rad)"),
        Factor("log_rate_hz", "Hz", "timing", 0.0, (500.0, 1000.0),
               "log sample rate (0: the simulation's, 1 / timestep); per dataset"),
        Factor("timestamp_jitter_s", "s", "timing", 0.0, (0.0, 2e-4),
               "standard deviation of each time stamp's error; per dataset"),
        Factor("drop_rate", "1", "timing", 0.0, (0.0, 0.01),
               "share of samples missing from the log; per dataset", SHARE),
        Factor("slope_deg", "deg", "terrain", 0.0, (0.0, 10.0),
               "ground slope (gravity tilted about a random horizontal axis)", SLOPE,
               circle_direction),
    )
}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Randomization:
    """Which factors vary and how (hashable: static under ``jit``).

    Attributes:
      ranges: (name, (low, high)) of each drawn factor, uniform per rollout.
      fixed: (name, value) of each factor fixed for every rollout (``--shift``).
    """

    ranges: tuple[tuple[str, tuple[float, float]], ...] = ()
    fixed: tuple[tuple[str, float], ...] = ()

    @property
    def active(self) -> tuple[str, ...]:
        """Names of the factors that differ from nominal in some rollout, in ``FACTORS`` order."""
        names = {n for n, _ in self.ranges} | {n for n, _ in self.fixed}
        return tuple(n for n in FACTORS if n in names)

    def __bool__(self) -> bool:
        return bool(self.ranges or self.fixed)

    def dataset_value(self, name: str) -> float:
        """A per-dataset (timing) factor's value: fixed by ``--shift``, else nominal."""
        return float(dict(self.fixed).get(name, FACTORS[name].nominal))

    def to_json(self) -> dict:
        """What a dataset manifest records of it."""
        return {"ranges": {n: list(r) for n, r in self.ranges}, "fixed": dict(self.fixed)}


NOMINAL = Randomization()


def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(where, None, f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise InputError(where, None, f"must be finite, got {text!r}")
    return value


def parse(randomize: str | None = None, shifts: tuple[str, ...] = ()) -> Randomization:
    """A ``Randomization`` of ``--randomize`` and ``--shift`` arguments.

    Args:
      randomize: comma-separated group names (``GROUPS`` but ``timing``, or
        ``all``: every per-rollout factor) and ``NAME=LOW:HIGH`` items (a
        factor's range); None: none.
      shifts: ``NAME=VALUE`` items: a factor fixed for every rollout.

    Raises:
      InputError: an unknown group or factor, a malformed item, a low above its high.
    """
    ranges: dict[str, tuple[float, float]] = {}
    explicit: set[str] = set()
    for item in (x.strip() for x in (randomize or "").split(",") if x.strip()):
        if "=" in item:
            name, _, spec = item.partition("=")
            name = name.strip()
            _known(name, "--randomize")
            if FACTORS[name].group == "timing":
                raise InputError("--randomize", name, "a per-dataset (timing) factor: "
                                 f"set it with --shift {name}=VALUE")  # fmt: skip
            lo, sep, hi = spec.partition(":")
            if not sep:
                raise InputError("--randomize", name, f"expected {name}=LOW:HIGH, got {item!r}")
            low, high = _number(lo, "--randomize"), _number(hi, "--randomize")
            _in_domain(name, low, "--randomize")
            _in_domain(name, high, "--randomize")
            if low > high:
                raise InputError("--randomize", name, f"low {low:g} is above high {high:g}")
            if name in explicit:
                raise InputError("--randomize", name, "given twice; give each range once")
            explicit.add(name)
            ranges[name] = (low, high)
        elif item == "timing":
            raise InputError("--randomize", None, "timing factors are per dataset: set them "
                             "with --shift (e.g. --shift log_rate_hz=500)")  # fmt: skip
        elif item == "all" or item in GROUPS:
            for f in FACTORS.values():
                if f.group != "timing" and (item == "all" or f.group == item):
                    ranges.setdefault(f.name, f.default_range)
        else:
            raise InputError(
                "--randomize",
                None,
                f"unknown group or factor {item!r}; groups: "
                f"{', '.join(g for g in GROUPS if g != 'timing')}, all; "
                f"factors: {', '.join(FACTORS)}",
            )
    fixed: dict[str, float] = {}
    for item in shifts:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep:
            raise InputError("--shift", None, f"expected NAME=VALUE, got {item!r}")
        _known(name, "--shift")
        number = _in_domain(name, _number(value, "--shift"), "--shift")
        if name in fixed:
            raise InputError("--shift", name, f"given twice ({fixed[name]:g} and {number:g}); "
                             "fix each factor once")  # fmt: skip
        if name in explicit:
            raise InputError("--shift", name, f"also drawn by --randomize {name}=LOW:HIGH; "
                             "fix it (--shift) or draw it (--randomize), not both")  # fmt: skip
        fixed[name] = number
        ranges.pop(name, None)  # a group's factor fixed by --shift is not drawn
    order = list(FACTORS)
    return Randomization(
        ranges=tuple(sorted(ranges.items(), key=lambda kv: order.index(kv[0]))),
        fixed=tuple(sorted(fixed.items(), key=lambda kv: order.index(kv[0]))),
    )


def check_rate(randomization: "Randomization", timestep_s: float) -> None:
    """Refuses a ``log_rate_hz`` above the simulation's rate (1 / ``timestep_s``).

    A log cannot be sampled faster than the physics steps; 0 means the simulation's rate.

    Raises:
      InputError: naming ``--shift log_rate_hz``, its value and the simulation's rate.
    """
    rate = dict(randomization.fixed).get("log_rate_hz", 0.0)
    if rate > 0 and rate > (1.0 + 1e-9) / timestep_s:
        raise InputError("--shift", "log_rate_hz", f"{rate:g} Hz is above the simulation's "
                         f"{1.0 / timestep_s:g} Hz (1 / the robot's timestep): a log cannot be "
                         "sampled faster than the physics (0: the simulation's rate)")  # fmt: skip


def _in_domain(name: str, value: float, option: str) -> float:
    """``value`` if factor ``name`` can take it (its ``Factor.domain``)."""
    f = FACTORS[name]
    if not f.domain.admits(value):
        raise InputError(option, name, f"must be {f.domain} [{f.unit}], got {value:g}")
    return value


def _known(name: str, option: str) -> None:
    if name not in FACTORS:
        raise InputError(option, name, f"unknown factor; factors: {', '.join(FACTORS)}")


def describe() -> str:
    """Every factor with its unit, group, nominal value and default range (``--help``)."""
    lines = []
    for f in FACTORS.values():
        lo, hi = f.default_range
        lines.append(f"{f.name} [{f.unit}] ({f.group}; nominal {f.nominal:g}, default range "
                     f"{lo:g}:{hi:g}): {f.doc}")  # fmt: skip
    return "\n".join(lines)


def draw(rand: Randomization, key: jax.Array) -> dict[str, jax.Array]:
    """One rollout's factor values (traceable; vmap over keys).

    Args:
      rand: the randomization (static).
      key: the rollout's key (``scenarios.rollout_keys``); folded with ``FACTOR_KEY_TAG``.

    Returns:
      dict of () float32 values of the active per-rollout factors, and for the
      factors with a random direction (``Factor.direction``: ``com_offset_m``,
      ``acc_bias_mps2``, ``gyro_bias_radps``, ``slope_deg``) a unit vector
      ``<name>_dir`` ((2,) or (3,)).
    """
    key = jax.random.fold_in(key, FACTOR_KEY_TAG)
    fixed, ranges = dict(rand.fixed), dict(rand.ranges)
    out = {}
    for i, name in enumerate(rand.active):
        f = FACTORS[name]
        if f.group == "timing":
            continue  # per dataset
        k_value, k_dir = jax.random.split(jax.random.fold_in(key, i))
        if name in fixed:
            out[name] = jnp.float32(fixed[name])
        else:
            lo, hi = ranges[name]  # factor ~ U(low, high)
            out[name] = jax.random.uniform(k_value, (), jnp.float32, lo, hi)
        if f.direction is not None:  # a unit vector ((2,) or (3,)) ~ U(circle or sphere)
            out[f"{name}_dir"] = f.direction(k_dir)
    return out


# ------------------------------------------------------------- where the factors act
#
# Each function below takes a rollout's factors (``draw``'s dict, or ``{}``) and
# returns what changes; a factor that is absent leaves its quantity untouched (no
# operation is traced for it), so the nominal rollout is the program it was.

#: Speed scale of the smooth Coulomb joint friction, tanh(qd / QD_FRICTION_RADPS).
QD_FRICTION_RADPS = 0.01
#: The factors ``model_fields`` changes in the MJX model.
MODEL_FACTORS = ("mass_scale", "com_offset_m", "link_mass_scale", "foot_radius_scale",
                 "joint_damping_scale", "slope_deg")  # fmt: skip
#: The factors between the controller's torque and the joint.
ACTUATOR_FACTORS = ("torque_lag_s", "torque_gain", "torque_limit_scale")


def slope_gravity_w(gravity_mps2: float, factors: dict) -> jax.Array | None:
    """(3,) gravity in W tilted by ``slope_deg`` towards ``slope_deg_dir``; None: no slope.

    The ground stays the plane z = 0 of W; gravity g (-cos s e_z + sin s [d, 0])
    makes it a slope of s degrees falling along the horizontal unit vector d.
    """
    if "slope_deg" not in factors:
        return None
    s = jnp.deg2rad(factors["slope_deg"])
    d = factors["slope_deg_dir"]
    return gravity_mps2 * jnp.stack([jnp.sin(s) * d[0], jnp.sin(s) * d[1], -jnp.cos(s)])


def model_fields(ids, model, factors: dict, gravity_mps2: float) -> dict:
    """The MJX model fields one rollout's robot and terrain factors replace.

    Args:
      ids: the robot's trunk, link, foot-geom and dof ids (``simulate._ids``;
        static numpy indices).
      model: the nominal MJX model.
      factors: the rollout's factors.
      gravity_mps2: the model's gravity magnitude [m/s^2].

    Returns:
      dict of field name -> replaced array (``model.replace(**fields)``), empty
      when no model factor is active.
    """
    out = {}
    mass, inertia, ipos = model.body_mass, model.body_inertia, model.body_ipos
    if "mass_scale" in factors:  # a payload: trunk mass and inertia x scale
        mass = mass.at[ids.trunk].multiply(factors["mass_scale"])
        inertia = inertia.at[ids.trunk].multiply(factors["mass_scale"])
    if "com_offset_m" in factors:  # trunk CoM moved horizontally (in B)
        shift = factors["com_offset_m"] * factors["com_offset_m_dir"]
        ipos = ipos.at[ids.trunk, :2].add(shift)
    if "link_mass_scale" in factors:
        mass = mass.at[ids.links].multiply(factors["link_mass_scale"])
        inertia = inertia.at[ids.links].multiply(factors["link_mass_scale"])
    if mass is not model.body_mass:
        out.update(body_mass=mass, body_inertia=inertia)
    if ipos is not model.body_ipos:
        out["body_ipos"] = ipos
    if "foot_radius_scale" in factors:
        scale = factors["foot_radius_scale"]
        out["geom_size"] = model.geom_size.at[ids.foot_geoms, 0].multiply(scale)
        out["geom_rbound"] = model.geom_rbound.at[ids.foot_geoms].multiply(scale)
    if "joint_damping_scale" in factors:
        out["dof_damping"] = model.dof_damping.at[ids.dofs].multiply(factors["joint_damping_scale"])
    gravity = slope_gravity_w(gravity_mps2, factors)
    if gravity is not None:
        out["opt"] = model.opt.replace(gravity=gravity.astype(model.opt.gravity.dtype))
    return out


def joint_friction_nm(torque_limit_nm, qd: jax.Array, factors: dict) -> jax.Array | None:
    """(12,) Coulomb joint friction torque, -f tanh(qd / QD_FRICTION_RADPS); None: none.

    f = ``joint_friction_frac`` x the joint's torque limit. Applied to the joint
    (``qfrc_applied``), after the torque sensor: the detector's contact from
    torques does not see it.
    """
    if "joint_friction_frac" not in factors:
        return None
    f = factors["joint_friction_frac"] * jnp.asarray(torque_limit_nm, qd.dtype)
    return -f * jnp.tanh(qd / QD_FRICTION_RADPS)


def actuate(
    torque_limit_nm,
    dt_s: float,
    factors: dict,
    tau_cmd: jax.Array,
    tau_prev: jax.Array,
    first: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """What the motors deliver of the commanded joint torques, and what their sensors read.

    Delivered u_k = g clip(y_k, +-l tau_max) with the first-order lag
    y_k = y_{k-1} + dt / (T + dt) (tau_k - y_{k-1}) (backward Euler of
    T dy/dt = tau - y; y_0 = tau_0), gain g (``torque_gain``), limit share l
    (``torque_limit_scale``), time constant T (``torque_lag_s``). The torque
    sensors read u_k / g: the motor's own torque estimate (current x nominal
    constant), so a gain error is model error the detector does not see.

    Args:
      torque_limit_nm: (12,) nominal motor limits.
      dt_s: the physics step [s].
      factors: the rollout's factors.
      tau_cmd: (12,) the controller's torques [Nm].
      tau_prev: (12,) the lag's state y_{k-1}.
      first: () bool, the first step (y_{k-1} undefined).

    Returns:
      (delivered (12,), lag state y_k (12,)).
    """
    y = tau_cmd
    if "torque_lag_s" in factors:
        a = dt_s / (factors["torque_lag_s"] + dt_s)
        y = jnp.where(first, tau_cmd, tau_prev + a * (tau_cmd - tau_prev))
    u = y
    if "torque_limit_scale" in factors:
        limit = factors["torque_limit_scale"] * jnp.asarray(torque_limit_nm, u.dtype)
        u = jnp.clip(u, -limit, limit)
    if "torque_gain" in factors:
        u = factors["torque_gain"] * u
    return u, y


def sensor_torque(delivered: jax.Array, factors: dict) -> jax.Array:
    """What the torque sensors read of the delivered torque (``actuate``): u / g."""
    if "torque_gain" in factors:
        return delivered / factors["torque_gain"]
    return delivered


def quantize_encoders(q: jax.Array, factors: dict) -> jax.Array:
    """Joint angles as an encoder of step ``encoder_resolution_rad`` reads them."""
    if "encoder_resolution_rad" not in factors:
        return q
    res = jnp.maximum(factors["encoder_resolution_rad"], 1e-12)
    return jnp.where(factors["encoder_resolution_rad"] > 0, jnp.round(q / res) * res, q)


def bias_noise(noise, factors: dict):
    """``noise`` (``sensors.SensorNoise``) plus ``acc_bias_mps2`` and ``gyro_bias_radps``."""
    if "acc_bias_mps2" in factors:
        noise = noise._replace(
            acc_bias=noise.acc_bias + factors["acc_bias_mps2"] * factors["acc_bias_mps2_dir"]
        )
    if "gyro_bias_radps" in factors:
        noise = noise._replace(
            gyro_bias=noise.gyro_bias + factors["gyro_bias_radps"] * factors["gyro_bias_radps_dir"]
        )
    return noise


def host_factors(factors: dict) -> dict:
    """The per-rollout values a dataset records: one (N,) array per active factor.

    ``factor_<name>``; directions as ``factor_<name>_dir`` (N, 2 or 3).
    """
    import numpy as np

    return {f"factor_{k}": np.asarray(v, np.float32) for k, v in factors.items()}


__all__ = [
    "FACTORS",
    "FACTOR_KEY_TAG",
    "GROUPS",
    "NONNEGATIVE",
    "POSITIVE",
    "SHARE",
    "SLOPE",
    "check_rate",
    "NOMINAL",
    "Domain",
    "Factor",
    "Randomization",
    "actuate",
    "bias_noise",
    "circle_direction",
    "describe",
    "draw",
    "host_factors",
    "joint_friction_nm",
    "model_fields",
    "quantize_encoders",
    "sensor_torque",
    "slope_gravity_w",
    "sphere_direction",
    "parse",
]
