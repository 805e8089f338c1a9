"""The registry of detectors: names (as in configs and ``--detector``) → ``core.Detector``.

Adding a detector is one file that builds its ``core.Detector`` and one line here; the
lists of names (``names``, ``exportable``) come from here, nowhere else.
"""

from jaxslip.detect import core, estimator, focchi, thesis
from jaxslip.errors import InputError

DETECTORS: dict[str, core.Detector] = {
    d.name: d
    for d in (
        thesis.DETECTOR,
        focchi.ONE_LEG,
        focchi.MULTI_LEG,
        estimator.DETECTOR,
    )
}


def get(name: str, source: str = "detector", field: str | None = None) -> core.Detector:
    """The detector called ``name``.

    Raises:
      InputError: no such detector (naming ``source``/``field`` and the known names).
    """
    try:
        return DETECTORS[name]
    except (KeyError, TypeError):
        known = ", ".join(DETECTORS)
        raise InputError(source, field, f"unknown detector {name!r} (known: {known})") from None


def names() -> tuple[str, ...]:
    """The registered detectors' names, in registry order."""
    return tuple(DETECTORS)


def exportable() -> tuple[str, ...]:
    """The names of the detectors with a C++ twin (``core.Detector.cpp``), in registry order."""
    return tuple(name for name, det in DETECTORS.items() if det.cpp is not None)
