"""Slip detectors: signals, thesis detector (hard and soft), baseline, metrics, runtime.

Public face (frames and units as in ``jaxslip``'s docstring):

* signals: ``scaled_velocity_deviation`` (ΔV̄, eq. 4.2.3),
  ``position_deviation`` (ΔP, eq. 4.2.6), ``lowpass`` (SPEC §10 filter);
* thesis detector: ``DetectorParams`` / ``make_params`` (one pytree for hard,
  soft and runtime), ``detect_leg`` (one leg's stream), ``detect`` (one log,
  vmapped over legs), ``masked_percentile``;
* baseline (SPEC §5): ``one_leg_median``, ``multi_leg_world``,
  ``integrate_base_velocity``, ``world_foot_velocities``;
* metrics (SPEC §9): ``detection_metrics``, ``slip_events``, ``Metrics``;
* runtime: ``Config``, ``load_config``, ``validate_config``, ``save_config``,
  ``detect_log`` (batch), ``StreamingDetector`` (one sample at a time).
"""

from jaxslip.detect.baseline import (
    integrate_base_velocity,
    multi_leg_world,
    one_leg_median,
    quat_to_rotmat,
    world_foot_velocities,
)
from jaxslip.detect.metrics import Metrics, detection_metrics, slip_events
from jaxslip.detect.runtime import (
    Config,
    StreamingDetector,
    detect_log,
    load_config,
    save_config,
    validate_config,
)
from jaxslip.detect.signals import lowpass, position_deviation, scaled_velocity_deviation
from jaxslip.detect.thesis import (
    PER_LEG_AXES,
    Detection,
    DetectorParams,
    detect,
    detect_leg,
    make_params,
    masked_percentile,
)

__all__ = [
    "PER_LEG_AXES",
    "Config",
    "Detection",
    "DetectorParams",
    "Metrics",
    "StreamingDetector",
    "detect",
    "detect_leg",
    "detect_log",
    "detection_metrics",
    "integrate_base_velocity",
    "load_config",
    "lowpass",
    "make_params",
    "masked_percentile",
    "multi_leg_world",
    "one_leg_median",
    "position_deviation",
    "quat_to_rotmat",
    "save_config",
    "scaled_velocity_deviation",
    "slip_events",
    "validate_config",
    "world_foot_velocities",
]
