"""Dataset-level entry points behind ``jaxslip tune``, ``evaluate`` and ``sweep``.

Each takes paths and settings, reports progress through callbacks and returns
what it wrote; ``jaxslip.cli`` only parses arguments and prints.
"""

import inspect
import pathlib
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from jaxslip import data, files, on_device, sharding
from jaxslip.detect import config as detect_config
from jaxslip.detect import core, metrics, registry, runtime
from jaxslip.errors import InputError
from jaxslip.tune import contact as contact_tuner
from jaxslip.tune import dataset, evaluate, operating, report, sweep, tuner
from jaxslip.tune.dataset import take
from jaxslip.tune.job import TuneJob

# --eps-v-mode of the command line -> evaluation calibration
CALIBRATION_OF_MODE = {"config": "config", "percentile": "log"}


def _sanitize(obj):
    """JSON-safe copy: non-finite floats become None, numpy scalars Python numbers."""
    if isinstance(obj, dict):
        return {str(k): _sanitize(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_sanitize(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _sanitize(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def _load(data_src, inputs, contact_source, f_min, extra_keys=()) -> dataset.Loaded:
    """A dataset directory, ``data.MemoryDataset`` or ``on_device.Simulation`` as ``Loaded``."""
    if isinstance(data_src, on_device.Simulation):
        return dataset.reduce_simulation(data_src, inputs, contact_source, f_min, extra_keys)
    return dataset.load(data_src, inputs, contact_source, f_min, extra_keys)


def _available(data_src) -> set[str]:
    """The arrays a dataset gives (``data.available_keys``; none if it cannot be read)."""
    if isinstance(data_src, on_device.Simulation):
        return data_src.keys()
    try:
        return data.available_keys(data_src)
    except (InputError, OSError, ValueError, IndexError, KeyError, TypeError):
        return set()  # loading the dataset reports what is wrong


def _name(data_src) -> str:
    return str(data_src)


def _data_record(data_src, manifest: dict) -> dict:
    return {
        "manifest": data.manifest_location(data_src),
        "scenario": manifest.get("scenario"),
        "seed": manifest.get("seed"),
        "rollouts": manifest.get("rollouts"),
        "seconds": manifest.get("seconds"),
        "labels": manifest.get("labels"),
        "keys": manifest.get("keys"),
    }


def tune_dataset(
    data_dir,
    out_path: str,
    report_dir: str | None = None,
    config: tuner.TunerConfig | None = None,
    contact_source: str = "estimated",
    contact_f_min: float | None = None,
    val_fraction: float = 0.25,
    split_seed: int = 0,
    init=None,
    grid: dict | None | str = "default",
    on_step: Callable[[dict], None] | None = None,
    on_stage: Callable[[str], None] | None = None,
    devices: sharding.Devices = None,
    gait: str | None = None,
    detector: str = "thesis",
    operating_point: str = "tuned",
    tune_contact: bool = False,
    contact_config: "contact_tuner.ContactTunerConfig | None" = None,
    allow_zero_f1: bool = False,
    *,
    job: TuneJob | None = None,
) -> dict:
    """Tunes a detector on a dataset, exports the SPEC §12 config, optionally writes the report.

    Args:
      data_dir: dataset directory, or a ``data.MemoryDataset`` (simulated in
        this process, never written: ``generate.simulate_scenario``).
      out_path: config file to write (atomically, via ``detect_config.save_config``).
      report_dir: report directory, or None.
      config: tuner settings (``TuneJob.config``); None: ``TunerConfig()``.
      contact_source: detector contact input (``TuneJob.contact_source``).
      contact_f_min: F_min of the contact estimate (``TuneJob.contact_f_min``).
      val_fraction: share of rollouts held out for validation (``TuneJob.val_fraction``).
      split_seed: seed of the train/validation split.
      init: starting parameters (``TuneJob.init``).
      grid: the report's grid search (``TuneJob.grid``).
      gait: tune on this gait's rollouts only (None: all).
      detector: the registered detector's name (``TuneJob.detector``).
      operating_point: ``"tuned"`` or ``"events"`` (``TuneJob.operating_point``).
      tune_contact: tune the contact estimate first (``TuneJob.tune_contact``).
      contact_config: the contact tuner's settings (``ContactTunerConfig``).
      allow_zero_f1: export although validation F1 is 0 (``TuneJob.allow_zero_f1``).
      on_step: tuner progress callback (``tuner.tune``).
      on_stage: called with a short text as each stage starts.
      devices: device selection (``sharding.job_mesh``; default: all local
        devices, of every process of a job); tuning and the report's grid
        search split rollouts over them. Recorded in the provenance
        (``device.devices_used``).
      job: the tune's settings as one value (``TuneJob.make``); given, the
        settings above are left out.

    Several processes (``sharding.initialize``): every process loads the whole
    dataset and runs the same tuning on the job's mesh (``sharding.job_mesh``:
    minibatch gradients, calibration, validation and the report's grid search
    split over every device of every process), so all reach the same result;
    process 0 writes the config and the report.

    Returns:
      The summary dict (also ``report.json`` when ``report_dir`` is given);
      ``unchanged`` is True (and ``outcome`` says so, as the config's
      ``provenance.tuner`` does) when no validation check beat the starting
      parameters, so the exported config holds them.

    Raises:
      TypeError: ``job`` given together with settings one by one.
    """
    settings = dict(
        detector=detector, config=config, contact_source=contact_source,
        contact_f_min=contact_f_min, val_fraction=val_fraction, split_seed=split_seed, init=init,
        grid=grid, gait=gait, operating_point=operating_point, tune_contact=tune_contact,
        contact_config=contact_config, allow_zero_f1=allow_zero_f1,
    )  # fmt: skip
    job = _job_of(job, settings)
    det, stage = job.detector, on_stage or (lambda _s: None)
    mesh = sharding.job_mesh(devices)
    files.writable_file(out_path, "out_path")
    t_start = time.perf_counter()
    stage("loading data")
    ready = _tune_data(job, data_dir, _inputs(det, data_dir, report_dir), stage)
    t_start += ready.contact_s  # "load" stays the load; "contact" apart
    loaded = ready.loaded
    train, val = take(loaded.batch, ready.tr), take(loaded.batch, ready.va)
    init = core.make_params(det) if job.init is None else job.init
    result, params, chosen, clock = _tune(job, ready, train, val, init, mesh, on_step, stage,
                                          _name(data_dir))  # fmt: skip
    outcome = result.outcome()
    if chosen is not None:  # "unchanged" is the gradient stage's; say what came after it
        fields = ", ".join(chosen.record["chosen_values"])
        outcome += f"; then {fields} set by the event-level operating point"
    provenance = _provenance(job, data_dir, ready, init, result, outcome, chosen, mesh)
    cfg = tuner.to_config(det, params, loaded.contact_f_min, provenance, loaded.robot)
    val_metrics = evaluate.evaluate_config(cfg, val)  # float64, as the runtime runs it
    provenance["validation_metrics"] = _sanitize(
        {k: v for k, v in val_metrics.items() if k != "per_leg"}
    )
    provenance["timing_s"] = _timing_s(t_start, clock, ready.contact_record, chosen)
    cfg = tuner.to_config(det, params, loaded.contact_f_min, provenance, loaded.robot)
    if sharding.is_lead():
        detect_config.save_config(cfg, out_path)
    summary = _summary(job, data_dir, ready, cfg, result, outcome, chosen, provenance, train)
    if report_dir is not None:
        stage("report: baselines and grid search")
        grid = dict(det.grid) if job.grid == "default" else job.grid
        comparison = report.compare(result, cfg, train, val, grid, mesh)
        summary["comparison"] = comparison
        summary = _sanitize(summary)
        if sharding.is_lead():
            report.write_report(report_dir, summary, report.figures(result, comparison))
    return _sanitize(summary)


def _job_of(job: TuneJob | None, settings: dict) -> TuneJob:
    """``job``, or the ``TuneJob`` of ``tune_dataset``'s settings given one by one.

    Raises:
      TypeError: ``job`` and a setting that is not ``tune_dataset``'s default, both.
    """
    if job is None:
        return TuneJob.make(**settings)
    defaults = inspect.signature(tune_dataset).parameters
    given = [k for k, v in settings.items() if v is not defaults[k].default]
    if given:
        raise TypeError(f"tune_dataset: the settings are in job; leave out {', '.join(given)}")
    return job


def _inputs(det: core.Detector, data_dir, report_dir) -> list[str]:
    """The detector's inputs, and with a report those of the reference methods the data have."""
    inputs = list(core.all_inputs(det))
    if report_dir is not None:  # the reference methods the dataset has inputs for
        available = _available(data_dir)
        inputs += [k for k in report.reference_inputs() if k not in inputs and k in available]
    return inputs


class _TuneData(NamedTuple):
    """A tune's data, loaded and split (``_tune_data``)."""

    loaded: dataset.Loaded  # valid rollouts (of the gait), contact re-estimated if tuned
    n: int  # number of valid rollouts
    tr: np.ndarray  # training rollouts (indices into loaded)
    va: np.ndarray  # validation rollouts
    contact_record: dict | None  # the contact tuning's record (tune.contact), or None
    contact_s: float  # wall clock of the contact tuning [s] (0.0 without)


def _tune_data(job: TuneJob, data_dir, inputs: list[str], stage) -> _TuneData:
    """Loads, checks and splits a tune's data; tunes the contact estimate first if asked.

    Raises:
      InputError: ``tune_contact`` with another contact source than ``"estimated"``,
        or data the loaders or ``check_contact`` refuse.
    """
    contact_source = job.contact_source
    if job.tune_contact and contact_source != "estimated":
        raise InputError("tune", "tune_contact", "needs the contact estimated from the torques "
                         f"(contact source 'estimated', got {contact_source!r})")  # fmt: skip
    raw = _CONTACT_RAW if job.tune_contact else ()
    loaded = _load(data_dir, inputs, contact_source, job.contact_f_min, raw)
    loaded = dataset.select_gait(loaded, job.gait, _name(data_dir))
    if contact_source in ("estimated", "fused"):
        check_contact(loaded, _name(data_dir))
    n = dataset.n_rollouts(loaded.batch)
    tr, va = dataset.split_rollouts(n, job.val_fraction, job.split_seed)
    contact_record, contact_s = None, 0.0
    if job.tune_contact:
        stage("tuning the contact estimate")
        t_contact = time.perf_counter()
        loaded, contact_record = _tune_contact(loaded, tr, va, job.contact_config, inputs)
        contact_s = time.perf_counter() - t_contact
    return _TuneData(loaded, n, tr, va, contact_record, contact_s)


def _tune(job: TuneJob, ready: _TuneData, train, val, init, mesh, on_step, stage, name: str):
    """Gradient tuning, the float64 calibration and the operating point of a tune.

    Returns:
      (``tuner.TuneResult``, the parameters to export, the ``operating.OperatingPoint``
      or None, the clock (``time.perf_counter``) as each stage ended: ``loaded``
      (before tuning), ``tuned``, ``calibrated``, ``chosen``).

    Raises:
      InputError: validation F1 0 at every check (``check_found_any``), unless
        ``allow_zero_f1``.
    """
    det = job.detector
    clock = {"loaded": time.perf_counter()}
    stage("tuning")
    result = tuner.tune(det, train, val, init, job.config, on_step=on_step, devices=mesh)
    clock["tuned"] = time.perf_counter()
    if not job.allow_zero_f1:
        check_found_any(result, val, name)
    params = tuner.calibrate_float64(det, result.params, train)
    clock["calibrated"] = time.perf_counter()
    chosen = None
    if job.operating_point == "events":
        stage("operating point")
        chosen = operating.choose(det, params, val, ready.loaded.factors["gait"][ready.va])
        params = chosen.params
    clock["chosen"] = time.perf_counter()
    return result, params, chosen, clock


def _provenance(job: TuneJob, data_dir, ready: _TuneData, init, result, outcome, chosen, mesh):
    """The config's provenance of a tune (before its validation metrics and timing)."""
    det, config, loaded = job.detector, job.config, ready.loaded
    return _sanitize(
        {
            "tool": "jaxslip tune",
            "detector": det.name,
            "data": {
                **_data_record(data_dir, loaded.manifest),
                "robot": loaded.robot.ref,
                "valid_rollouts": int(ready.n),
                "invalid_rollouts": loaded.n_invalid,
                "contact_source": job.contact_source,
                "gait": job.gait,
            },
            "split": {
                "seed": job.split_seed,
                "val_fraction": job.val_fraction,
                "train_rollouts": loaded.rollout_index[ready.tr].tolist(),
                "val_rollouts": loaded.rollout_index[ready.va].tolist(),
            },
            "tuner": {
                "seed": config.seed,
                "loss": config.loss,
                "steps_run": result.steps_run,
                "best_step": result.best_step,
                "unchanged": result.unchanged,
                "outcome": outcome,
                "val_temperature": config.validation_temperature(),
                "learning_rate": config.learning_rate,
                "temperature": [config.temperature_start, config.temperature_end],
                "batch_rollouts": config.batch_rollouts,
                "max_steps": config.steps,
                "eval_every": config.eval_every,
                "patience": config.patience,
                "window_s": config.window_s,
                "burn_in_s": config.burn_in_s,
                "per_leg": config.per_leg,
                "tuned_fields": list(core.tunable_names(det)),
                "init": core.as_floats(det, init),
                "seconds": result.seconds,
            },
            "validation_metrics": result.val_metrics,
            "operating_point": {"criterion": "tuned"} if chosen is None else chosen.record,
            "contact": _contact_provenance(loaded.contact_f_min, ready.contact_record),
            "versions": data.versions(),
            "device": data.device_info(mesh),
        }
    )


def _summary(job: TuneJob, data_dir, ready: _TuneData, cfg, result, outcome, chosen,
             provenance: dict, train) -> dict:  # fmt: skip
    """What ``tune_dataset`` returns (before the report's comparison)."""
    return {
        "data": _name(data_dir),
        "split": f"{len(ready.tr)} training / {len(ready.va)} validation rollouts (valid), "
        f"{ready.loaded.n_invalid} invalid dropped; contact input: {job.contact_source}",
        "tuned": cfg.to_json() | {"provenance": None},
        "unchanged": result.unchanged,
        "outcome": outcome,
        "operating_point": None if chosen is None else operating.summary(chosen.record),
        "timing_s": provenance["timing_s"],
        "history": result.history,
        "soft_hard_agreement": tuner.soft_hard_agreement(
            job.detector, result.params, train, job.config.temperature_end, result.scales
        ),
    }


def _timing_s(t_start: float, clock: dict, contact_record, chosen) -> dict:
    """Wall clock of a tune's stages, compilation included [s] (``provenance.timing_s``)."""
    timing = {  # wall clock of this call's stages, compilation included
        "load": clock["loaded"] - t_start,
        "tune": clock["tuned"] - clock["loaded"],
        "calibrate_and_validate": time.perf_counter()
        - clock["tuned"]
        - (clock["chosen"] - clock["calibrated"]),
    }
    if contact_record is not None:
        timing["contact"] = contact_record["seconds"]
    if chosen is not None:
        timing["operating_point"] = clock["chosen"] - clock["calibrated"]
    return timing


#: Least share of true-stance samples the contact estimate must call contact before a tune
#: reads the data (``check_contact``): a sane estimate agrees in over 90 % (``jaxslip robot
#: check`` asks 90 % of its walks); one far below reads torques that are not the robot's.
MIN_STANCE_AGREEMENT = 0.5


def check_contact(loaded: dataset.Loaded, name: str) -> None:
    """Refuses data whose contact estimate misses most of the true stance (a bad torque record).

    Raises:
      InputError: the estimate agrees with the true contact in fewer than
        ``MIN_STANCE_AGREEMENT`` of the stance samples (naming the share and tau's p99).
    """
    b = loaded.batch
    stance, _ = metrics.contact_agreement(b.log["contact"], b.stance)["pooled"]
    stance = float(stance)
    if not stance < MIN_STANCE_AGREEMENT:  # NaN (no stance at all) passes: nothing to judge
        return
    tau = loaded.extra.get("tau")
    told = "" if tau is None else f" (|tau| p99 {np.percentile(np.abs(tau), 99):.3g} Nm)"
    raise InputError(name, "tau", f"the contact estimate from the torques{told} agrees with "
                     f"the true contact in only {100 * stance:.1f} % of stance samples (at least "
                     f"{100 * MIN_STANCE_AGREEMENT:g} % expected): the torques recorded are not "
                     "what the legs carry; nothing tuned")  # fmt: skip


def check_found_any(result: tuner.TuneResult, val: dataset.Batch, name: str) -> None:
    """Refuses to export a tune that found nothing: validation F1 0 at every check.

    Only where the validation rollouts hold labelled slips (F1 is 0 then because the
    detector flagged none of them, or flagged only outside them); without any there is
    nothing to find and the config is exported as it is.

    Raises:
      InputError: validation F1 0 at the start and at every later check.
    """
    f1 = result.history.get("val_f1") or []
    slips = int(np.sum(np.asarray(val.label) & np.asarray(val.stance)))
    if not f1 or any(v > 0 for v in f1) or slips == 0:
        return
    raise InputError(name, None, f"validation F1 is 0 at all {len(f1)} checks (the start "
                     f"included) although the validation rollouts hold {slips} slipping "
                     "samples: the detector finds none of them on these data; no config "
                     "written (look at the data with jaxslip evaluate; --allow-zero-f1 writes "
                     "it anyway)",
                     )  # fmt: skip


_CONTACT_RAW = ("q", "qd", "tau", "gravity_b")


def _tune_contact(loaded: dataset.Loaded, tr, va, config, inputs):
    """``loaded`` with its contact (and flag-gate ratio) re-estimated by the tuned contact model."""
    from jaxslip.model import contact as contact_model

    t = loaded.batch.t
    arrays = {k: loaded.extra[k] for k in _CONTACT_RAW} | {"contact_true": loaded.batch.stance}
    init = loaded.contact_f_min
    if not isinstance(init, contact_model.ContactParams):
        init = None  # a quasi-static F_min: start from the robot's dynamic defaults
    tuned, record = contact_tuner.tune_contact(
        loaded.robot, {k: v[tr] for k, v in arrays.items()}, {k: v[va] for k, v in arrays.items()},
        t, loaded.factors["gait"][va], init=init, config=config,
    )  # fmt: skip
    with_ratio = dataset.RATIO in inputs
    est = dataset.estimate_contact(loaded.robot, *(arrays[k] for k in _CONTACT_RAW), tuned,
                                   with_ratio=with_ratio, t=t)  # fmt: skip
    log = dict(loaded.batch.log)
    log["contact"], ratio = est if with_ratio else (est, None)
    if ratio is not None:
        log[dataset.RATIO] = ratio
    extra = {k: v for k, v in loaded.extra.items() if k not in _CONTACT_RAW}
    return loaded._replace(batch=loaded.batch._replace(log=log), contact_f_min=tuned,
                           extra=extra), record  # fmt: skip


def _contact_provenance(model, record) -> dict:
    """What the config records of its contact estimate: the model, and its tuning if any."""
    from jaxslip.model import contact as contact_model

    if not isinstance(model, contact_model.ContactParams):
        return {"model": "quasi-static ||F|| > contact_f_min (SPEC §3, zero q̈)"}
    out = {"model": "dynamic (SPEC §3; jaxslip.model.contact.dynamic_contact)"}
    out["tuning"] = record if record is not None else "none: the given or the robot's defaults"
    return out


def evaluate_dataset(
    config_path: str,
    data_dir,
    eps_v_mode: str = "config",
    contact_source="estimated",
    gait: str | None = None,
    allow_robot_mismatch: bool = False,
) -> dict:
    """SPEC §9 metrics of a config on a dataset's valid rollouts (``jaxslip evaluate``).

    Args:
      config_path: SPEC §12 config (schema 1 loads as the thesis detector).
      data_dir: dataset directory (or a ``data.MemoryDataset``).
      eps_v_mode: ``"config"`` (the config's calibrated thresholds) or
        ``"percentile"`` (recalibrated on each rollout, the thesis's offline way).
      contact_source: detector contact input (``dataset.CONTACT_SOURCES``).
      gait: evaluate this gait's rollouts only (None: all).
      allow_robot_mismatch: run a config on a dataset of another robot
        (refused otherwise, ``runtime.check_dataset_robot``).

    Returns:
      dict with the pooled metrics at top level, ``per_leg`` {LF, RF, LH, RH},
      and ``n_rollouts``, ``n_invalid``, ``eps_v_mode``, ``gait``, ``config``,
      ``detector``, ``data``.
    """
    cfg = detect_config.load_config(config_path)
    if eps_v_mode not in CALIBRATION_OF_MODE:
        raise InputError("evaluate", "eps_v_mode", f"must be one of {tuple(CALIBRATION_OF_MODE)}")
    base_vel = evaluate.estimates_base_velocity(cfg.det)
    inputs = core.all_inputs(cfg.det)
    inputs = tuple(dict.fromkeys((*inputs, "imu_gyro_b"))) if base_vel else inputs
    truth = evaluate.TRUTH_KEYS if base_vel else ()
    loaded = _load(data_dir, inputs, contact_source, cfg.contact_model, truth)
    runtime.check_dataset_robot(cfg, loaded.robot, _name(data_dir), allow_robot_mismatch)
    loaded = dataset.select_gait(loaded, gait, _name(data_dir))
    out = evaluate.evaluate_config(cfg, loaded.batch, CALIBRATION_OF_MODE[eps_v_mode])
    if base_vel:
        ice = loaded.factors["ice_fraction"] > 0
        out |= evaluate.base_velocity_errors(cfg.det, cfg.params, loaded.batch, loaded.extra, ice)
    out.update(
        gait=gait,
        detector=cfg.detector,
        n_rollouts=dataset.n_rollouts(loaded.batch),
        n_invalid=loaded.n_invalid,
        eps_v_mode=eps_v_mode,
        contact_source=contact_source,
        config=str(config_path),
        data=_name(data_dir),
        robot=loaded.robot.ref,
    )
    return _sanitize(out)


def sweep_dataset(
    data_dir: str,
    out_dir: str,
    grid: dict,
    factors: tuple[str, ...] = (),
    eps_v_mode: str = "calibrated",
    config_path: str | None = None,
    contact_source: str = "estimated",
    block_size: int = 8,
    on_block: Callable[[int, int], None] | None = None,
    devices: sharding.Devices = None,
    detector: str | None = None,
    allow_robot_mismatch: bool = False,
) -> pathlib.Path:
    """Resumable sweep of a detector's hard form on a dataset (``jaxslip sweep``), with heatmaps.

    Args:
      data_dir: dataset directory, or a ``data.MemoryDataset`` (``jaxslip sweep --simulate``;
        a rerun resumes when it simulates the same rollouts).
      out_dir: sweep directory (``sweep.run_sweep``).
      grid: values per scalar field of the detector (fields not given, or
        given as None, take the config's value, or the detector's default).
      factors: scenario factors to bin by (``sweep.factor_bins``).
      eps_v_mode: ``sweep.EPS_V_MODES``.
      config_path: config giving the detector and the fixed parameters (and
        the calibrated thresholds in ``"config"`` mode).
      contact_source: detector contact input.
      block_size: grid points per vmapped block.
      on_block: progress callback.
      devices: device selection (``sharding.job_mesh``; default: all local
        devices, of every process of a job) the rollouts are split over;
        recorded per run in ``OUT/provenance.json``. Several processes: each
        loads the dataset, every block runs over the job's devices, and
        process 0 writes the sweep's files.
      detector: the detector to sweep (default: the config's, else "thesis").
      allow_robot_mismatch: sweep a config on a dataset of another robot.

    Returns:
      Path of ``results.csv``.
    """
    mesh = sharding.job_mesh(devices)
    cfg = detect_config.load_config(config_path) if config_path else None
    name = detector or (cfg.detector if cfg else "thesis")
    det = registry.get(name, "sweep", "detector")
    if cfg is not None and cfg.detector != det.name:
        raise InputError(str(config_path), "detector",
                         f"is {cfg.detector!r}, but the sweep is of {det.name!r}")  # fmt: skip
    base = cfg.params if cfg is not None else core.make_params(det)
    values = {k: v for k, v in grid.items() if v is not None}
    if eps_v_mode == "config":
        if cfg is None:
            raise InputError("sweep", "eps_v_mode", "'config' needs a config (--config)")
        driving = [p.name for p in det.fields if p.calibrates and len(values.get(p.name, ())) > 1]
        if driving:
            raise InputError("sweep", driving[0], "cannot sweep a field that sets calibrated "
                             "thresholds with --eps-v-mode config")  # fmt: skip
    f_min = cfg.contact_model if cfg else None
    loaded = _load(data_dir, core.all_inputs(det), contact_source, f_min)
    if cfg is not None:
        runtime.check_dataset_robot(cfg, loaded.robot, _name(data_dir), allow_robot_mismatch)
    g = sweep.parameter_grid(det, base, **values)
    bins = sweep.factor_bins(loaded.factors, factors)
    identity = {
        "data": data.source_identity(data_dir),
        "rollouts": loaded.rollout_index.tolist(),
        "contact_source": contact_source,
        "config": str(config_path) if config_path else None,
        "robot": loaded.robot.ref,
    }
    provenance = {"tool": "jaxslip sweep", "versions": data.versions(),
                  "device": data.device_info(mesh)}  # fmt: skip
    path = sweep.run_sweep(
        out_dir, g, loaded.batch, identity, bins, None, eps_v_mode, block_size, on_block, mesh,
        provenance,
    )  # fmt: skip
    if not sharding.is_lead():
        return path
    swept = {k: sorted(set(g.points[:, i].tolist())) for i, k in enumerate(g.names)}
    pngs = report.sweep_heatmaps(sweep.read_results(path), swept)
    for png_name, png in pngs.items():
        files.atomic_write_bytes(pathlib.Path(out_dir) / png_name, lambda f, png=png: f.write(png))
    return path
