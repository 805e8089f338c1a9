"""The settings of one tune: ``TuneJob``, the value ``pipeline.tune_dataset`` runs."""

import dataclasses
from typing import Any

from jaxslip.detect import core, registry
from jaxslip.errors import InputError
from jaxslip.tune import contact as contact_tuner
from jaxslip.tune import operating, tuner


@dataclasses.dataclass(frozen=True)
class TuneJob:
    """One tune's settings: what ``jaxslip tune`` runs on a dataset (``tune_dataset``).

    The one value that carries them from the command line to the tune (build it
    with ``TuneJob.make``, which checks them). Where the data come from, where the
    config and the report go, the progress callbacks and the devices are
    ``tune_dataset``'s arguments.

    Attributes:
      detector: the registered detector to tune.
      config: tuner settings (its seed draws the minibatches).
      contact_source: detector contact input (``dataset.CONTACT_SOURCES``).
      contact_f_min: F_min [N] of the contact estimate (written to the config);
        None: the dataset robot's default (``Robot.contact_f_min_n``).
      val_fraction: share of valid rollouts held out for validation.
      split_seed: seed of the train/validation split.
      init: starting parameters (default: the detector's defaults; for the
        thesis detector its crawl values, m 0.3, p 99, ε_p 0.03, 20 Hz).
      grid: values per field of the report's grid search; ``"default"``: the
        detector's ``grid``; None: skip it.
      gait: tune on this gait's rollouts only (``"crawl"`` or ``"trot"``;
        None: all). Recorded in the provenance.
      operating_point: ``"tuned"`` (the parameters as gradient tuning leaves
        them) or ``"events"``: then the detector's ``operating_grid`` fields
        (estimator: θ_on, D, φ) are chosen on the validation rollouts by the
        event-level criterion of ``jaxslip.tune.operating`` (per gait, ≤ 1
        false alarm per leg-minute, F1 kept, highest event recall), recorded in the
        provenance (``operating_point``).
      tune_contact: first tune the dynamic contact estimate's parameters against
        ``contact_true`` on the same training / validation split
        (``jaxslip.tune.contact``; ``contact_source`` "estimated" only), starting
        from ``contact_f_min`` (a ``ContactParams``) or the robot's defaults; the
        detector is then tuned on the tuned estimate, and the config carries it.
      contact_config: the contact tuner's settings (``ContactTunerConfig``).
      allow_zero_f1: export even when the validation F1 is 0 at every check although the
        validation rollouts hold slips (``check_found_any``; refused by default).
    """

    detector: core.Detector
    config: tuner.TunerConfig = dataclasses.field(default_factory=tuner.TunerConfig)
    contact_source: str = "estimated"
    contact_f_min: Any = None
    val_fraction: float = 0.25
    split_seed: int = 0
    init: Any = None
    grid: dict | None | str = "default"
    gait: str | None = None
    operating_point: str = "tuned"
    tune_contact: bool = False
    contact_config: "contact_tuner.ContactTunerConfig | None" = None
    allow_zero_f1: bool = False

    @classmethod
    def make(
        cls,
        detector: "str | core.Detector" = "thesis",
        config: tuner.TunerConfig | None = None,
        contact_source: str = "estimated",
        contact_f_min=None,
        val_fraction: float = 0.25,
        split_seed: int = 0,
        init=None,
        grid: dict | None | str = "default",
        gait: str | None = None,
        operating_point: str = "tuned",
        tune_contact: bool = False,
        contact_config: "contact_tuner.ContactTunerConfig | None" = None,
        allow_zero_f1: bool = False,
    ) -> "TuneJob":
        """A checked ``TuneJob``.

        ``detector``: a registered detector's name (or the detector itself, as the
        command line resolves ``--detector``); ``config``: None is the default
        ``TunerConfig()``; the rest as the attributes.

        Raises:
          InputError: an unknown detector or operating point, or ``"events"`` for a
            detector without operating-point fields.
        """
        det = (
            detector
            if isinstance(detector, core.Detector)
            else registry.get(detector, "tune", "detector")
        )
        if operating_point not in operating.OPERATING_POINTS:
            raise InputError(
                "tune",
                "operating_point",
                f"must be one of {operating.OPERATING_POINTS}, got {operating_point!r}",
            )
        if operating_point == "events":
            operating.grid_fields(det)  # refuses a detector without one before any work
        return cls(
            detector=det, config=config or tuner.TunerConfig(), contact_source=contact_source,
            contact_f_min=contact_f_min, val_fraction=val_fraction, split_seed=split_seed,
            init=init, grid=grid, gait=gait, operating_point=operating_point,
            tune_contact=tune_contact, contact_config=contact_config,
            allow_zero_f1=allow_zero_f1,
        )  # fmt: skip


__all__ = ["TuneJob"]
