"""Scenario presets: the thesis layouts (SPEC §7) and the randomised ``random``.

A scenario turns (robot, seed, rollout index) into one rollout's ``RolloutParams``.
Each rollout's key is ``fold_in(PRNGKey(seed), index)``, so rollout i is the
same whatever the batch size, chunking or number of devices.

Presets (robot starts at the origin heading +x, ground mu 1.0, ice mu 0.01 for
crawl and 0.02 for trot, see ``CRAWL_ICE_MU`` and ``TROT_ICE_MU``; SPEC §7's
0.08 is ``ICE_MU``; speeds, slab positions and track widths are the robot's
defaults, ``robot.defaults.preset_*`` — HyQ's below):

* ``crawl-one``: crawl at 0.02 m/s; an ice slab ahead of LF only: LF lands on
  it at its first step and slides; the hind legs never reach it.
* ``crawl-multi``: crawl; one slab on each leg's track, placed so the legs meet
  ice in turn LF -> RF -> LH -> RH, one step each.
* ``trot-one``: trot at 0.2 m/s; a slab on LF's track that LH does not reach
  within the rollout.
* ``trot-multi``: trot at 0.2 m/s; a slab across both front tracks (LF and
  RF), ending before the hind legs reach it.
* ``random``: the tuning distribution: gait (crawl or trot), speed, heading,
  lateral speed, yaw rate, step height, period, ground friction, 0-4 ice
  patches on the path, sensor noise; all ranges in ``RandomRanges``.
"""

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip.model import controller, gait, randomize, sensors, simulate, terrain
from jaxslip.robots.robot import Robot

ICE_MU = 0.08
# Trot presets use ice below the `random` range: a trot that keeps its trunk
# level asks its stance feet for little tangential force (about mg d / h for a
# CoM d off the diagonal), so on mu 0.08 nothing slips and on 0.03 little
# (measured 2026-12-14, 5.5 s: trot-one LF 79 ms of slip at mu 0.03, 654 ms at
# 0.02; trot-multi LF/RF 76/47 ms at 0.03, 592/507 ms at 0.02; at 0.01
# trot-multi falls within 10 s).
TROT_ICE_MU = 0.02
# Crawl presets: the quasi-static crawl (trunk <= 0.08 m/s, level) asks its
# stance feet for little tangential force, so nothing slips on the thesis's
# mu 0.08 (measured 2026-12-14, 10 s, period 1.2 s: crawl-one LF 0 ms of slip at
# 0.08, 87 ms at 0.02, 1178 ms at 0.01; crawl-multi LF/RF 130/123 ms at 0.02,
# 828/983 ms at 0.01). The former crawl's slips came from its 0.3 m/s lunges
# between support triangles.
CRAWL_ICE_MU = 0.01
GROUND_MU = 1.0
# The trot presets' slab (``robot.defaults.trot_slab_x_m``; HyQ: x 0.68-1.05 m):
# the front feet (x 0.37 at start) are on it from about 2.3 s to 4.4 s at 0.2 m/s;
# the hind feet (x -0.37) reach it only after about 6 s, past the preset's 5.5 s.


@dataclasses.dataclass(frozen=True)
class RandomRanges:
    """Ranges of the ``random`` scenario (uniform unless stated).

    The robot-sized ranges (speeds, heights, periods, sways, patch sizes and
    placement) come from the robot (``for_robot``: its ``Defaults``, Froude-scaled
    from its leg length); the dimensionless ones have their defaults here.
    """

    crawl_speed_mps: tuple
    trot_speed_mps: tuple
    lateral_speed_mps: tuple
    yaw_rate_rps: tuple
    crawl_step_height_m: tuple
    trot_step_height_m: tuple
    crawl_period_s: tuple  # one leg's slot; the cycle is 4x
    crawl_sway_m: tuple  # lateral CoM offset during a pair of swings
    trot_period_s: tuple
    patch_size_m: tuple
    patch_lateral_m: tuple
    patch_start_m: float  # patches lie from this far ahead of the trunk (the front feet) [m]
    p_trot: float = 0.5  # probability of trot (else crawl)
    trot_duty: tuple = (0.6, 0.7)
    ground_mu: tuple = (0.6, 1.2)
    ice_mu: tuple = (0.03, 0.15)  # trot
    # crawl: slipperier ice, or its quasi-static feet would hardly ever slide
    # (see CRAWL_ICE_MU)
    crawl_ice_mu: tuple = (0.005, 0.05)
    max_patches: int = terrain.MAX_PATCHES
    noise_scale: tuple = (0.5, 1.5)

    @classmethod
    def for_robot(cls, robot: Robot, **overrides) -> "RandomRanges":
        """The ranges for ``robot`` (its ``Defaults``), with ``overrides``."""
        d = robot.defaults
        values = dict(
            crawl_speed_mps=d.crawl_speed_mps,
            trot_speed_mps=d.trot_speed_mps,
            lateral_speed_mps=d.lateral_speed_mps,
            yaw_rate_rps=d.yaw_rate_rps,
            crawl_step_height_m=d.crawl_step_height_range_m,
            trot_step_height_m=d.trot_step_height_range_m,
            crawl_period_s=d.crawl_period_range_s,
            crawl_sway_m=d.crawl_sway_range_m,
            trot_period_s=d.trot_period_range_s,
            patch_size_m=d.patch_size_m,
            patch_lateral_m=d.patch_lateral_m,
            patch_start_m=d.patch_start_m,
        )
        values.update(overrides)
        return cls(**values)


PRESETS = ("crawl-one", "crawl-multi", "trot-one", "trot-multi")
SCENARIOS = PRESETS + ("random",)
DEFAULT_SECONDS = {
    "crawl-one": 10.0,
    "crawl-multi": 22.0,
    "trot-one": 5.5,
    "trot-multi": 5.5,
    "random": 10.0,
}


class _Layout(NamedTuple):
    gait: gait.GaitParams
    terrain: terrain.Terrain


def _stride_w(params: gait.GaitParams) -> float:
    """Distance the trunk travels per gait cycle [m] (= each foot's world stride)."""
    cycle = float(params.period_s) * (4.0 if int(params.gait) == gait.CRAWL else 1.0)
    return float(params.vel_cmd_b[0]) * cycle


def _preset_layout(robot: Robot, name: str) -> _Layout:
    feet = gait.nominal_feet_b(robot)  # nominal feet in B = W at start
    d = robot.defaults
    band = d.track_band_m  # half width of a leg's track [m]

    def track(leg, x_lo, x_hi, mu=CRAWL_ICE_MU):
        y = feet[leg, 1]
        return ((x_lo, y - band), (x_hi, y + band), mu)

    if name == "crawl-one":
        p = gait.default_params(robot, "crawl", d.preset_crawl_one_speed_mps,
                                period_s=d.preset_crawl_period_s)  # fmt: skip
        x = feet[0, 0] + 0.05
        return _Layout(p, terrain.with_patches(GROUND_MU, [track(0, x, x + 0.5)]))
    if name == "crawl-multi":
        p = gait.default_params(robot, "crawl", d.preset_crawl_multi_speed_mps,
                                period_s=d.preset_crawl_period_s)  # fmt: skip
        s = _stride_w(p)
        patches = []
        # leg i meets ice at its (i+1)-th touchdown: a slab one stride long
        # around that foothold (the foot lands about (k - 1/2) strides ahead)
        for k, leg in enumerate((0, 1, 2, 3), start=1):
            centre = feet[leg, 0] + (k - 0.5) * s
            patches.append(track(leg, centre - 0.4 * s, centre + 0.4 * s))
        return _Layout(p, terrain.with_patches(GROUND_MU, patches))
    slab_x = d.trot_slab_x_m
    if name == "trot-one":
        p = gait.default_params(robot, "trot", d.preset_trot_speed_mps)
        return _Layout(
            p, terrain.with_patches(GROUND_MU, [track(0, slab_x[0], slab_x[1], TROT_ICE_MU)])
        )
    if name == "trot-multi":
        p = gait.default_params(robot, "trot", d.preset_trot_speed_mps)
        slab = ((slab_x[0], feet[1, 1] - band), (slab_x[1], feet[0, 1] + band), TROT_ICE_MU)
        return _Layout(p, terrain.with_patches(GROUND_MU, [slab]))
    raise ValueError(f"unknown preset {name!r}")


def _uniform(key, lo_hi):
    lo, hi = lo_hi
    return jax.random.uniform(key, minval=lo, maxval=hi)


def _random_rollout(robot: Robot, key: jax.Array, ranges: RandomRanges, seconds: float):
    """One rollout of the ``random`` scenario (traceable; vmap over keys)."""
    k = iter(jax.random.split(key, 24))
    is_trot = jax.random.bernoulli(next(k), ranges.p_trot)  # gait ~ Bernoulli(p_trot)
    speed = jnp.where(
        is_trot, _uniform(next(k), ranges.trot_speed_mps), _uniform(next(k), ranges.crawl_speed_mps)
    )  # forward speed ~ U(range of the gait)
    lateral = _uniform(next(k), ranges.lateral_speed_mps) * jnp.where(is_trot, 1.0, 0.2)
    yaw_rate = _uniform(next(k), ranges.yaw_rate_rps) * jnp.where(is_trot, 1.0, 0.1)
    step_h = jnp.where(
        is_trot,
        _uniform(next(k), ranges.trot_step_height_m),
        _uniform(next(k), ranges.crawl_step_height_m),
    )
    period = jnp.where(
        is_trot, _uniform(next(k), ranges.trot_period_s), _uniform(next(k), ranges.crawl_period_s)
    )
    base = gait.default_params(robot, "trot")
    g = base._replace(
        gait=jnp.where(is_trot, gait.TROT, gait.CRAWL).astype(jnp.int32),
        vel_cmd_b=jnp.stack([speed, lateral]).astype(jnp.float32),
        yaw_rate=yaw_rate,
        step_height_m=step_h,
        period_s=period,
        duty=_uniform(next(k), ranges.trot_duty),
    )
    yaw0 = jax.random.uniform(next(k), minval=-jnp.pi, maxval=jnp.pi)  # heading ~ U(-pi, pi)
    # ice patches on the path: centre a distance d ahead of the front feet
    # (d ~ U(0, travel + 0.3 m)), lateral offset ~ U(range), sizes ~ U(range)
    k_ = ranges.max_patches
    n_patches = jax.random.randint(next(k), (), 0, k_ + 1)  # count ~ U{0..K}
    travel = speed * jnp.maximum(seconds - gait.STAND_S - 0.5 * gait.RAMP_S, 0.0)
    d = jax.random.uniform(next(k), (k_,), minval=0.0, maxval=1.0) * (travel + 0.3)
    lat = jax.random.uniform(
        next(k), (k_,), minval=ranges.patch_lateral_m[0], maxval=ranges.patch_lateral_m[1]
    )
    size = jax.random.uniform(
        next(k), (k_, 2), minval=ranges.patch_size_m[0], maxval=ranges.patch_size_m[1]
    )
    direction = jnp.stack([speed, lateral]) / jnp.linalg.norm(jnp.stack([speed, lateral]))
    normal = jnp.stack([-direction[1], direction[0]])
    centre_b = (ranges.patch_start_m + d)[:, None] * direction + lat[:, None] * normal
    c, s = jnp.cos(yaw0), jnp.sin(yaw0)
    rot = jnp.array([[c, -s], [s, c]])
    centre_w = centre_b @ rot.T
    mu_ice = jax.random.uniform(
        next(k), (k_,), minval=ranges.ice_mu[0], maxval=ranges.ice_mu[1]
    )  # ice mu ~ U(range)
    t = terrain.Terrain(
        ground_mu=_uniform(next(k), ranges.ground_mu),  # ground mu ~ U(range)
        patch_lo_w=centre_w - 0.5 * size,
        patch_hi_w=centre_w + 0.5 * size,
        patch_mu=mu_ice,
        patch_active=jnp.arange(k_) < n_patches,
    )
    noise = sensors.sample_noise(
        next(k), sensors.NoiseLevels(), _uniform(next(k), ranges.noise_scale)
    )  # noise levels ~ U(0, level * scale), scale ~ U(range)
    g = g._replace(crawl_sway_m=_uniform(next(k), ranges.crawl_sway_m))  # sway ~ U(range)
    mu_ice_crawl = jax.random.uniform(
        next(k), (k_,), minval=ranges.crawl_ice_mu[0], maxval=ranges.crawl_ice_mu[1]
    )  # crawl: ice mu ~ U(crawl range)
    t = t._replace(patch_mu=jnp.where(is_trot, t.patch_mu, mu_ice_crawl))
    return g, t, noise, yaw0


def rollout_params(
    robot: Robot,
    scenario: str,
    seed: int,
    indices: np.ndarray,
    seconds: float | None = None,
    noise_scale: float = 1.0,
    ranges: RandomRanges | None = None,
    randomization: randomize.Randomization = randomize.NOMINAL,
) -> simulate.RolloutParams:
    """Batched ``RolloutParams`` for rollouts ``indices`` of a scenario.

    Args:
      robot: the robot.
      scenario: one of ``SCENARIOS``.
      seed: dataset seed.
      indices: (B,) global rollout indices.
      seconds: rollout duration (``random`` places patches along the path
        travelled in that time); default ``DEFAULT_SECONDS``.
      noise_scale: multiplies the sensor noise levels (presets: the defaults;
        ``random``: the per-rollout draws, so 1 is the training distribution).
      ranges: ``random`` only: the distribution (default ``RandomRanges.for_robot``).
      randomization: the sim-to-real factors drawn per rollout
        (``randomize.draw``; any scenario); the nominal default adds none.

    Returns:
      RolloutParams with a leading axis of size B.
    """
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; expected one of {list(SCENARIOS)}")
    seconds = DEFAULT_SECONDS[scenario] if seconds is None else float(seconds)
    keys = rollout_keys(seed, indices)
    ctrl = controller.default_params(robot)
    ranges = RandomRanges.for_robot(robot) if ranges is None else ranges
    n = len(indices)
    bcast = lambda tree: jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), tree)  # noqa: E731
    if scenario == "random":
        # patch centres are rotated with a matrix product: full float32 on every device
        with jax.default_matmul_precision(simulate.MATMUL_PRECISION):
            g, t, noise, yaw0 = jax.vmap(lambda kk: _random_rollout(robot, kk, ranges, seconds))(
                jax.vmap(lambda kk: jax.random.fold_in(kk, 1))(keys)
            )
        noise = jax.tree.map(lambda x: x * jnp.float32(noise_scale), noise)
        xy0 = jnp.zeros((n, 2), jnp.float32)
    else:
        layout = _preset_layout(robot, scenario)
        g, t = bcast(layout.gait), bcast(layout.terrain)
        noise = jax.vmap(
            lambda kk: sensors.sample_noise(
                jax.random.fold_in(kk, 1), sensors.NoiseLevels(), noise_scale
            )
        )(keys)
        yaw0 = jnp.zeros(n, jnp.float32)
        xy0 = jnp.zeros((n, 2), jnp.float32)
    factors = {}
    if randomization:
        factors = jax.vmap(lambda kk: randomize.draw(randomization, kk))(keys)
        noise = jax.vmap(randomize.bias_noise)(noise, factors)
    return simulate.RolloutParams(
        gait=g,
        ctrl=bcast(ctrl),
        terrain=t,
        noise=noise,
        init_xy_w=xy0,
        init_yaw=yaw0.astype(jnp.float32),
        factors=factors,
    )


def rollout_keys(seed: int, indices: np.ndarray) -> jax.Array:
    """(B,) PRNG keys of rollouts ``indices``: ``fold_in(key(seed), i)``."""
    root = jax.random.key(int(seed))
    return jax.vmap(lambda i: jax.random.fold_in(root, i))(jnp.asarray(indices, jnp.uint32))


def sim_keys(seed: int, indices: np.ndarray) -> jax.Array:
    """(B,) keys for the per-step sensor noise of rollouts ``indices``."""
    return jax.vmap(lambda kk: jax.random.fold_in(kk, 2))(rollout_keys(seed, indices))


def uniform_ground(
    robot: Robot, gait_name: str, speed_mps: float, mu: float, n: int = 1, **gait_overrides
) -> simulate.RolloutParams:
    """Rollouts on uniform ground without ice or noise (walking tests).

    ``gait_overrides`` replace fields of ``gait.default_params`` (e.g. a crawl
    slot so long that no leg lifts: the robot stands).
    """
    p = simulate.RolloutParams(
        gait=gait.default_params(robot, gait_name, speed_mps, **gait_overrides),
        ctrl=controller.default_params(robot),
        terrain=terrain.uniform(mu),
        noise=sensors.ideal(),
        init_xy_w=jnp.zeros(2, jnp.float32),
        init_yaw=jnp.float32(0.0),
    )
    return jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), p)


__all__ = [
    "CRAWL_ICE_MU",
    "DEFAULT_SECONDS",
    "GROUND_MU",
    "ICE_MU",
    "PRESETS",
    "SCENARIOS",
    "RandomRanges",
    "rollout_keys",
    "rollout_params",
    "sim_keys",
    "uniform_ground",
]
