"""Slip detectors behind one protocol: core, thesis, Focchi, estimator, signals, metrics.

Public face (frames and units as in ``jaxslip``'s docstring):

* protocol: ``Detector`` (a record of pure functions: signals, flags — hard
  and soft from one rule —, calibrate, soft scales, streaming step), ``Param``
  (a field: default, range, tuner transform), ``make_params``; the registry
  ``DETECTORS`` / ``get_detector`` (@DETECTOR_NAMES@; C++ export:
  @EXPORTABLE_NAMES@);
* shared signals: ``scaled_velocity_deviation`` (ΔV̄, eq. 4.2.3),
  ``position_deviation`` (ΔP, eq. 4.2.6), ``lowpass`` (SPEC §10 filter),
  ``masked_percentile``;
* metrics (SPEC §9): ``detection_metrics``, ``slip_events``, ``Metrics``;
* config (SPEC §12, ``config``): ``Config``, ``load_config``, ``validate_config``,
  ``save_config``, ``make_config``;
* runtime: ``detect_log`` (batch), ``StreamingDetector`` (one sample at a time);
  ``export_cpp`` writes an exportable config's C++ detector.
"""

from jaxslip.detect import registry
from jaxslip.detect.config import (
    Config,
    load_config,
    make_config,
    save_config,
    validate_config,
)
from jaxslip.detect.core import Detector, Param, make_params
from jaxslip.detect.metrics import Metrics, detection_metrics, slip_events
from jaxslip.detect.registry import DETECTORS
from jaxslip.detect.registry import get as get_detector
from jaxslip.detect.runtime import StreamingDetector, detect_log
from jaxslip.detect.signals import (
    lowpass,
    masked_percentile,
    position_deviation,
    scaled_velocity_deviation,
)

__all__ = [
    "DETECTORS",
    "Config",
    "Detector",
    "Metrics",
    "Param",
    "StreamingDetector",
    "detect_log",
    "detection_metrics",
    "get_detector",
    "load_config",
    "lowpass",
    "make_config",
    "make_params",
    "masked_percentile",
    "position_deviation",
    "save_config",
    "scaled_velocity_deviation",
    "slip_events",
    "validate_config",
]

# the names in the docstring come from the registry: no list kept by hand
if __doc__:  # None under python -OO
    __doc__ = __doc__.replace(
        "@DETECTOR_NAMES@", ", ".join(f'``"{n}"``' for n in registry.names())
    ).replace("@EXPORTABLE_NAMES@", ", ".join(f'``"{n}"``' for n in registry.exportable()))
