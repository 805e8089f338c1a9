"""Logs, configs and a build helper for the C++ export's tests and benchmark.

* ``write_csv``: a log dict as a CSV robot log (``jaxslip.logs`` column names), every
  double written with 17 significant digits (exact) so that the C++ and Python readers
  see the same values;
* ``synthetic_logs``: the foot-level logs of ``_detect_data`` (crawl; trot with jittered
  time stamps) with IMU columns;
* ``sim_logs``: the stored ``tests/frozen/sim_dataset`` rollouts, foot level with the
  simulator's contact, and joint level (q, qd, q_des, qd_des, tau, gravity, IMU) whose
  contact the readers estimate from the torques; for rollout 7 also foot level with
  contact from the torques and joint level with the simulator's contact;
* ``configs``: an untuned and a tuned-like config of each exportable detector;
* ``compile_driver``: ``g++ -O2 -std=c++17`` of an exported ``detect_csv.cpp``.
"""

import pathlib
import shutil
import subprocess

import numpy as np
from _detect_data import synthetic_log, with_imu

from jaxslip import logs
from jaxslip.detect import core, registry, runtime

HERE = pathlib.Path(__file__).resolve().parent
SIM_DATASET = HERE / "frozen" / "sim_dataset"
CXXFLAGS = ("-O2", "-std=c++17", "-Wall", "-Wextra", "-Werror")
CSV_KEYS = (*logs.FOOT_KEYS, *logs.JOINT_KEYS, "tau", "contact", "gravity_b", *logs.IMU_KEYS)
Q_DES_LEAD = 10  # joint-level logs: q_des[k] = q[k + 10], a reference the joints track


def write_csv(path, log, keys=CSV_KEYS) -> pathlib.Path:
    """Writes the arrays of ``log`` named in ``keys`` (those present) as a CSV log."""
    present = ["t", *(k for k in keys if k in log)]
    n = np.shape(log["t"])[0]
    names, cols = [], []
    for key in present:
        x = np.asarray(log[key], np.float64).reshape(n, -1)
        names += logs.csv_columns(key)
        cols.append(x)
    table = np.concatenate(cols, axis=1)
    row = ",".join(["%.17g"] * table.shape[1])
    lines = [",".join(names)] + [row % tuple(r) for r in table.tolist()]
    path = pathlib.Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path


def synthetic_logs(n: int = 4000) -> dict[str, dict]:
    """Foot-level logs with contact and IMU (``_detect_data``), n samples each.

    4000 as the sim rollouts: one chunk shape for ``runtime.detect_log``'s kernels.
    """
    out = {}
    rng = np.random.default_rng(11)
    out["synthetic_crawl"] = with_imu(synthetic_log(rng, n=n, slip=(300, 700)), rng)
    rng = np.random.default_rng(12)
    log = synthetic_log(rng, n=n, gait="trot", slip=(500, 800), uniform=False)
    out["synthetic_trot"] = with_imu(log, rng)
    for log in out.values():
        log.pop("label")
        log.pop("base_quat_w")
    return out


def sim_logs(samples: int | None = None) -> dict[str, dict]:
    """The frozen sim rollouts (3 x 4 s): ``sim<i>_feet``, ``sim<i>_joints`` (and two mixed)."""
    with np.load(SIM_DATASET / "chunk_00000.npz") as d:
        arrays = {k: d[k] for k in d.files}
    t = arrays["t"][:samples]
    n = t.shape[0]
    out = {}
    for i, r in enumerate(arrays["rollout_index"]):

        def get(key, i=i):
            return np.asarray(arrays[key][i][:n], np.float64)

        imu = {"imu_gyro_b": get("imu_gyro_b"), "imu_acc_b": get("imu_acc_b"),
               "gravity_b": get("gravity_b")}  # fmt: skip
        feet = {k: get(k) for k in logs.FOOT_KEYS}
        out[f"sim{int(r)}_feet"] = {"t": t, **feet, "contact": arrays["contact_true"][i][:n],
                                    **imu}  # fmt: skip
        q, qd = get("q"), get("qd")
        lead = np.minimum(np.arange(n) + Q_DES_LEAD, n - 1)
        out[f"sim{int(r)}_joints"] = {"t": t, "q": q, "qd": qd, "q_des": q[lead],
                                      "qd_des": qd[lead], "tau": get("tau"), **imu}  # fmt: skip
    # the other two input combinations, on the rollout with the most slips
    feet, joints = out["sim7_feet"], out["sim7_joints"]
    torques = {k: joints[k] for k in ("q", "qd", "tau")}
    out["sim7_feet_torques"] = {k: v for k, v in feet.items() if k != "contact"} | torques
    out["sim7_joints_contact"] = joints | {"contact": feet["contact"]}
    return out


def configs() -> dict[str, runtime.Config]:
    """Two configs per exportable detector: defaults, and tuned-like values on every branch.

    The tuned-like thesis config has per-leg ε_v and no low-pass; the tuned-like
    estimator a bias state (σ_bias > 0), LSE's restoration weight 1, no low-pass, a
    debounce, per-leg thresholds and a flag gate (φ 0.55): float64 values, as a config
    file holds them.
    """
    thesis, estimator = registry.get("thesis"), registry.get("estimator")

    def config(det, f_min, **params):
        obj = {"schema_version": 2, "detector": det.name,
               "params": core.as_floats(det, core.make_params(det)) | params,
               "contact_f_min": f_min, "provenance": {}}  # fmt: skip
        return runtime.validate_config(obj, det.name)

    return {
        "thesis_untuned": config(thesis, 50.0, eps_v=[0.5] * 4, eps_p=0.005),
        "thesis_tuned": config(
            thesis, 42.5, margin_m=0.2137, eps_v=[0.61, 0.47, 0.73, 0.52],
            eps_v_percentile=93.1, eps_p=0.00173, lowpass_cutoff_hz=None,
        ),
        "estimator_untuned": config(estimator, 50.0),
        "estimator_tuned": config(
            estimator, 47.5, sigma_acc=0.0123, sigma_bias=0.0031, sigma_leg=0.0417, gate=23.7,
            restore_weight=1.0, lowpass_cutoff_hz=None, threshold_mps=[0.071, 0.064, 0.093, 0.088],
            hysteresis=0.63, min_duration_s=0.003, flag_contact_fraction=0.55,
        ),
    }  # fmt: skip


def compiler() -> str | None:
    """The C++ compiler to use (``g++``, else ``c++``), or None."""
    return shutil.which("g++") or shutil.which("c++")


def compile_driver(src_dir, exe, extra=()) -> subprocess.Popen:
    """Starts ``g++ -O2 -std=c++17 -Wall -Wextra -Werror DIR/detect_csv.cpp -o EXE``."""
    cmd = [compiler(), *CXXFLAGS, *extra, str(pathlib.Path(src_dir) / "detect_csv.cpp"),
           "-o", str(exe)]  # fmt: skip
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
