"""Dataset-level entry points behind ``jaxslip tune``, ``evaluate`` and ``sweep``.

Each takes paths and settings, reports progress through callbacks and returns
what it wrote; ``jaxslip.cli`` only parses arguments and prints.
"""

import pathlib
import time
from collections.abc import Callable

import numpy as np

from jaxslip import data, files, generate, sharding
from jaxslip.detect import core, metrics, registry, runtime
from jaxslip.errors import InputError
from jaxslip.tune import contact as contact_tuner
from jaxslip.tune import dataset, evaluate, operating, report, sweep, tuner
from jaxslip.tune.dataset import take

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
    """A dataset directory, a ``data.MemoryDataset`` or a ``generate.Simulation`` as ``Loaded``."""
    if isinstance(data_src, generate.Simulation):
        return dataset.reduce_simulation(data_src, inputs, contact_source, f_min, extra_keys)
    return dataset.load(data_src, inputs, contact_source, f_min, extra_keys)


def _available(data_src) -> set[str]:
    """The arrays a dataset gives (``data.available_keys``; none if it cannot be read)."""
    if isinstance(data_src, generate.Simulation):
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
) -> dict:
    """Tunes a detector on a dataset, exports the SPEC §12 config, optionally writes the report.

    Args:
      data_dir: dataset directory, or a ``data.MemoryDataset`` (simulated in
        this process, never written: ``generate.simulate_scenario``).
      out_path: config file to write (atomically, via ``runtime.save_config``).
      report_dir: report directory, or None.
      config: tuner settings (its seed draws the minibatches); default ``TunerConfig()``.
      contact_source: detector contact input (``dataset.CONTACT_SOURCES``).
      contact_f_min: F_min [N] of the contact estimate (written to the config);
        None: the dataset robot's default (``Robot.contact_f_min_n``).
      val_fraction: share of valid rollouts held out for validation.
      split_seed: seed of the train/validation split.
      init: starting parameters (default: the detector's defaults; for the
        thesis detector its crawl values, m 0.3, p 99, ε_p 0.03, 20 Hz).
      grid: values per field of the report's grid search; ``"default"``: the
        detector's ``grid``; None: skip it.
      on_step: tuner progress callback (``tuner.tune``).
      on_stage: called with a short text as each stage starts.
      devices: device selection (``sharding.job_mesh``; default: all local
        devices, of every process of a job); tuning and the report's grid
        search split rollouts over them. Recorded in the provenance
        (``device.devices_used``).
      gait: tune on this gait's rollouts only (``"crawl"`` or ``"trot"``;
        None: all). Recorded in the provenance.
      detector: the registered detector to tune.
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
    """
    det = registry.get(detector, "tune", "detector")
    if operating_point not in operating.OPERATING_POINTS:
        raise InputError(
            "tune",
            "operating_point",
            f"must be one of {operating.OPERATING_POINTS}, got {operating_point!r}",
        )
    if operating_point == "events":
        operating.grid_fields(det)  # refuses a detector without one before any work
    stage = on_stage or (lambda _s: None)
    mesh = sharding.job_mesh(devices)
    config = config or tuner.TunerConfig()
    files.writable_file(out_path, "out_path")
    t_start = time.perf_counter()
    stage("loading data")
    inputs = list(core.all_inputs(det))
    if report_dir is not None:  # the reference methods the dataset has inputs for
        available = _available(data_dir)
        inputs += [k for k in report.reference_inputs() if k not in inputs and k in available]
    if tune_contact and contact_source != "estimated":
        raise InputError("tune", "tune_contact", "needs the contact estimated from the torques "
                         f"(contact source 'estimated', got {contact_source!r})")  # fmt: skip
    raw = _CONTACT_RAW if tune_contact else ()
    loaded = _load(data_dir, inputs, contact_source, contact_f_min, raw)
    loaded = dataset.select_gait(loaded, gait, _name(data_dir))
    contact_f_min, robot = loaded.contact_f_min, loaded.robot
    if contact_source in ("estimated", "fused"):
        check_contact(loaded, _name(data_dir))
    n = dataset.n_rollouts(loaded.batch)
    tr, va = dataset.split_rollouts(n, val_fraction, split_seed)
    contact_record = None
    if tune_contact:
        stage("tuning the contact estimate")
        t_contact = time.perf_counter()
        loaded, contact_record = _tune_contact(loaded, tr, va, contact_config, inputs)
        contact_f_min = loaded.contact_f_min
        t_start += time.perf_counter() - t_contact  # "load" stays the load; "contact" apart
    train, val = take(loaded.batch, tr), take(loaded.batch, va)
    init = core.make_params(det) if init is None else init
    t_loaded = time.perf_counter()
    stage("tuning")
    result = tuner.tune(det, train, val, init, config, on_step=on_step, devices=mesh)
    t_tuned = time.perf_counter()
    if not allow_zero_f1:
        check_found_any(result, val, _name(data_dir))
    params = tuner.calibrate_float64(det, result.params, train)
    t_calibrated = time.perf_counter()
    chosen = None
    if operating_point == "events":
        stage("operating point")
        chosen = operating.choose(det, params, val, loaded.factors["gait"][va])
        params = chosen.params
    t_chosen = time.perf_counter()
    outcome = result.outcome()
    if chosen is not None:  # "unchanged" is the gradient stage's; say what came after it
        fields = ", ".join(chosen.record["chosen_values"])
        outcome += f"; then {fields} set by the event-level operating point"
    manifest = loaded.manifest
    provenance = _sanitize(
        {
            "tool": "jaxslip tune",
            "detector": det.name,
            "data": {
                **_data_record(data_dir, manifest),
                "robot": robot.ref,
                "valid_rollouts": int(n),
                "invalid_rollouts": loaded.n_invalid,
                "contact_source": contact_source,
                "gait": gait,
            },
            "split": {
                "seed": split_seed,
                "val_fraction": val_fraction,
                "train_rollouts": loaded.rollout_index[tr].tolist(),
                "val_rollouts": loaded.rollout_index[va].tolist(),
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
            "contact": _contact_provenance(contact_f_min, contact_record),
            "versions": data.versions(),
            "device": data.device_info(mesh),
        }
    )
    cfg = tuner.to_config(det, params, contact_f_min, provenance, robot)
    val_metrics = evaluate.evaluate_config(cfg, val)  # float64, as the runtime runs it
    provenance["validation_metrics"] = _sanitize(
        {k: v for k, v in val_metrics.items() if k != "per_leg"}
    )
    provenance["timing_s"] = {  # wall clock of this call's stages, compilation included
        "load": t_loaded - t_start,
        "tune": t_tuned - t_loaded,
        "calibrate_and_validate": time.perf_counter() - t_tuned - (t_chosen - t_calibrated),
    }
    if contact_record is not None:
        provenance["timing_s"]["contact"] = contact_record["seconds"]
    if chosen is not None:
        provenance["timing_s"]["operating_point"] = t_chosen - t_calibrated
    cfg = tuner.to_config(det, params, contact_f_min, provenance, robot)
    if sharding.is_lead():
        runtime.save_config(cfg, out_path)
    summary = {
        "data": _name(data_dir),
        "split": f"{len(tr)} training / {len(va)} validation rollouts (valid), "
        f"{loaded.n_invalid} invalid dropped; contact input: {contact_source}",
        "tuned": cfg.to_json() | {"provenance": None},
        "unchanged": result.unchanged,
        "outcome": outcome,
        "operating_point": None if chosen is None else operating.summary(chosen.record),
        "timing_s": provenance["timing_s"],
        "history": result.history,
        "soft_hard_agreement": tuner.soft_hard_agreement(
            det, result.params, train, config.temperature_end, result.scales
        ),
    }
    if report_dir is not None:
        stage("report: baselines and grid search")
        grid = dict(det.grid) if grid == "default" else grid
        comparison = report.compare(result, cfg, train, val, grid, mesh)
        summary["comparison"] = comparison
        summary = _sanitize(summary)
        if sharding.is_lead():
            report.write_report(report_dir, summary, report.figures(result, comparison))
    return _sanitize(summary)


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
    cfg = runtime.load_config(config_path)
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
    cfg = runtime.load_config(config_path) if config_path else None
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
