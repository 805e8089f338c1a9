"""The C++ export (``jaxslip.detect.export_cpp``): compiled, it gives Python's flags.

Four configs (an untuned and a tuned-like one of each exportable detector) are exported
and compiled once each (``g++ -O2 -std=c++17 -Wall -Wextra -Werror``, in parallel, module
fixture): ``detect_csv.cpp`` for three of them, and for ``estimator_tuned``
``tests/cpp/api_check.cpp`` (the API checks, then detect_csv's command line), built with
``-march=native -ffp-contract=fast`` too: the header must keep its results where the
compiler may fuse multiply-adds. On every test log, foot level with contact given and
joint level with contact from the torques, the C++ flags must equal
``runtime.StreamingDetector``'s fed from ``jaxslip.logs.read_log`` of the same CSV, and
``runtime.detect_log``'s.

With the feet given, the C++ mirrors the Python steppers operation for operation: their
filtered signals must be equal bit for bit (the contact being the same booleans). Feet
from joints and contact from torques are computed by Python in batch JAX (XLA fuses
multiply-adds), so those signals and forces agree to rounding only; a contact that
differs is reported (a warning with the count and the forces' distance to F_min), and the
flags are then compared with the Python stepper fed the C++'s contact.
"""

import subprocess
import warnings

import _export_cpp_data as cpp_data
import numpy as np
import pytest

from jaxslip import cli, logs, robots, schema
from jaxslip.detect import core, export_cpp, registry, runtime
from jaxslip.errors import InputError
from jaxslip.model import contact as contact_model
from jaxslip.model import kinematics

HYQ = robots.load("hyq")

pytestmark = pytest.mark.skipif(
    cpp_data.compiler() is None, reason="no C++ compiler (g++ or c++) on PATH: C++ export untested"
)

CONFIGS = cpp_data.configs()
LOG_F_MIN = 50.0  # read_log's F_min (static in its jit: one compile); others threshold grf_b
SIGNALS = {"thesis": ("dv_bar", "dp"), "estimator": ("slip_speed",)}
API_CONFIG = "estimator_tuned"


class Build:
    """The exported folders and their compilers, waited for on first use."""

    def __init__(self, root):
        self.root = root
        self._procs, self._output = {}, {}
        for name, cfg in CONFIGS.items():
            export_cpp.export(cfg, root / name, HYQ.chain)
            if name == API_CONFIG:
                src = cpp_data.HERE / "cpp" / "api_check.cpp"
                cmd = [cpp_data.compiler(), *cpp_data.CXXFLAGS, "-march=native",
                       "-ffp-contract=fast", f"-I{root / name}", str(src),
                       "-o", str(self.path(name))]  # fmt: skip
                self._procs[name] = subprocess.Popen(
                    cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
                )
            else:
                self._procs[name] = cpp_data.compile_driver(root / name, self.path(name))

    def path(self, name):
        return self.root / name / ("api_check" if name == API_CONFIG else "detect_csv")

    def wait(self, name) -> str:
        """The compiler's output, once it has finished (at most one wait per process)."""
        if name not in self._output:
            self._output[name] = self._procs[name].communicate()[0]
        return self._output[name]

    def exe(self, name):
        out = self.wait(name)
        assert self._procs[name].returncode == 0, f"compiling {name} failed:\n{out}"
        return self.path(name)


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    b = Build(tmp_path_factory.mktemp("cpp"))
    yield b
    for name in b._procs:  # reap the compilers even where a test failed first
        b.wait(name)


LOGS = tuple(cpp_data.synthetic_logs()) + tuple(cpp_data.sim_logs())


@pytest.fixture(scope="module")
def csv_logs(tmp_path_factory, build):
    """name -> (CSV path, read_log of it at LOG_F_MIN), written while the compilers run."""
    del build  # started first, so that Python's work overlaps the compilers
    root = tmp_path_factory.mktemp("logs")
    out = {}
    for name, log in (cpp_data.synthetic_logs() | cpp_data.sim_logs()).items():
        path = cpp_data.write_csv(root / f"{name}.csv", log)
        out[name] = (path, logs.read_log(path, contact_f_min=LOG_F_MIN))
    return out


def run_cpp(exe, csv, out, *extra):
    res = subprocess.run([str(exe), str(csv), str(out), *extra], capture_output=True, text=True)
    return res


def read_cpp(path):
    """detect_csv's output: a function of a column prefix -> (T, 4) values."""
    with open(path) as f:
        names = f.readline().strip().split(",")
    tab = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return lambda prefix: tab[:, [names.index(f"{prefix}_{leg}") for leg in schema.LEGS]]


def python_contact(log, f_min):
    """``log`` with read_log's contact (and force ratio) at ``f_min``: its own, or from its GRFs."""
    if "grf_b" not in log or f_min == LOG_F_MIN:
        return log
    ratio = contact_model.force_ratio(log["grf_b"], f_min)
    return {**log, "contact": np.linalg.norm(log["grf_b"], axis=-1) > f_min,
            "contact_force_ratio": ratio}  # fmt: skip


def stream(cfg, log):
    """StreamingDetector flags and its signals after every step."""
    det = runtime.StreamingDetector(cfg)
    keys = core.input_keys(cfg.det, log)
    n = log["t"].shape[0]
    flags = np.zeros((n, 4), bool)
    sig = {s: np.zeros((n, 4)) for s in SIGNALS[cfg.detector]}
    for k in range(n):
        flags[k] = det.step({key: log[key][k] for key in keys})
        for s in sig:
            sig[s][k] = getattr(det, s)
    return flags, sig


@pytest.mark.parametrize("log_name", LOGS)
@pytest.mark.parametrize("config", tuple(CONFIGS))
def test_cpp_flags_equal_python(build, csv_logs, tmp_path, config, log_name):
    cfg = CONFIGS[config]
    path, log = csv_logs[log_name]
    log = python_contact(log, cfg.contact_f_min)
    res = run_cpp(build.exe(config), path, tmp_path / "flags.csv", "--signals")
    assert res.returncode == 0, res.stderr
    cols = read_cpp(tmp_path / "flags.csv")
    slip = cols("slip").astype(bool)
    contact = cols("contact").astype(bool)
    joint_level = "_joints" in log_name  # feet from q, qd (q_des, qd_des)
    torque_contact = "grf_b" in log  # contact from q, qd, tau
    differ = contact != log["contact"]
    if differ.any():  # the C++ (libm) and XLA forces fell on two sides of F_min
        grf = np.linalg.norm(log["grf_b"], axis=-1)[differ]
        warnings.warn(f"{config} on {log_name}: contact differs on {differ.sum()} leg-samples "
                      f"(|F| - F_min = {np.abs(grf - cfg.contact_f_min).max():.3g} N at most); "
                      "flags compared with the C++ contact", stacklevel=1)  # fmt: skip
        np.testing.assert_allclose(grf, cfg.contact_f_min, rtol=1e-12)  # only ties
        log = {**log, "contact": contact}
    phi = float(cfg.params.flag_contact_fraction) if cfg.detector == "estimator" else 1.0
    if torque_contact and phi < 1.0:  # the flag gate: C++ ratio from its own ||F||
        ratio = cols("grf_norm") / cfg.contact_f_min
        differ = (ratio > phi) != (log["contact_force_ratio"] > phi)
        if differ.any():
            warnings.warn(
                f"{config} on {log_name}: flag gate differs on {differ.sum()} "
                "leg-samples; flags compared with the C++ ratio",
                stacklevel=1,
            )
            np.testing.assert_allclose(ratio[differ], phi, rtol=1e-12)  # only ties
            log = {**log, "contact_force_ratio": ratio}
        gate_only = (log["contact_force_ratio"] > phi) & ~log["contact"]
        assert gate_only.any()  # the gate is exercised: legs between phi F_min and F_min
    flags, sig = stream(cfg, log)
    batch = runtime.detect_log(log, cfg)["slip"]
    np.testing.assert_array_equal(slip, flags, err_msg="C++ vs StreamingDetector")
    np.testing.assert_array_equal(slip, batch, err_msg="C++ vs detect_log")
    if log_name == "synthetic_crawl":  # every config flags its slip: more than zeros compared
        assert slip.any()
    for name, values in sig.items():
        if joint_level:  # Python's feet from batch JAX kinematics
            np.testing.assert_allclose(cols(name), values, rtol=1e-11, atol=1e-15)
        else:  # the same double operations: bit for bit
            np.testing.assert_array_equal(cols(name), values, err_msg=name)
    if torque_contact:
        np.testing.assert_allclose(
            cols("grf_norm"), np.linalg.norm(log["grf_b"], axis=-1), rtol=1e-13
        )
    else:
        assert np.isnan(cols("grf_norm")).all()


@pytest.mark.parametrize("log_name", ["sim3_joints", "synthetic_trot"])
def test_api_reset_time_check_and_no_allocation(build, csv_logs, tmp_path, log_name):
    """tests/cpp/api_check.cpp passes on a joint-level and a foot-level log."""
    path = csv_logs[log_name][0]
    res = run_cpp(build.exe(API_CONFIG), path, tmp_path / "flags.csv")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "api ok" in res.stdout and "FAILED" not in res.stdout
    assert res.stdout.count("api ") == 4  # the exported detector and both classes


def _mutate(path, dst, edit):
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    header, rows = edit(header, rows)
    dst.write_text("\n".join([",".join(header)] + [",".join(r) for r in rows]) + "\n")
    return dst


def _drop(*names):
    def edit(header, rows):
        keep = [j for j, n in enumerate(header) if n not in names]
        return [header[j] for j in keep], [[r[j] for j in keep] for r in rows]

    return edit


def _set(name, row, value):
    def edit(header, rows):
        rows[row - 2][header.index(name)] = value  # row: the file's line number
        return header, rows

    return edit


def _cells(row, n):
    def edit(header, rows):
        rows[row - 2] = rows[row - 2][:n]
        return header, rows

    return edit


def _time_repeats(row):
    def edit(header, rows):
        rows[row - 2][0] = rows[row - 3][0]
        return header, rows

    return edit


def _zero_gravity(row):
    def edit(header, rows):
        for name in logs.csv_columns("gravity_b"):
            rows[row - 2][header.index(name)] = "0.0"
        return header, rows

    return edit


MALFORMED = [
    ("estimator_untuned", "synthetic_crawl", _drop("imu_gyro_b_y"),
     "imu_gyro_b_y: missing column (needed for imu_gyro_b)"),
    ("estimator_untuned", "synthetic_crawl", _drop(*logs.csv_columns("imu_acc_b")),
     "imu_acc_b_x: missing column (detector 'estimator' needs imu_acc_b)"),
    ("thesis_untuned", "synthetic_crawl", _drop(*logs.csv_columns("foot_vel_des_b")),
     "foot_vel_des_b_LF_x: missing column (need all of"),
    ("thesis_untuned", "sim5_joints", _drop(*logs.csv_columns("tau")),
     "tau_LF_HAA: missing column (contact is absent, so it is estimated from q, qd, tau)"),
    ("thesis_untuned", "synthetic_crawl", _set("foot_vel_b_LF_x", 5, "abc"),
     "foot_vel_b_LF_x: not a number in row 5: 'abc'"),
    ("thesis_untuned", "synthetic_crawl", _set("foot_pos_b_RH_z", 9, " "),
     "foot_pos_b_RH_z: NaN or inf in row 9"),
    ("estimator_tuned", "sim3_joints", _set("q_LH_KFE", 30, "inf"),
     "q_LH_KFE: NaN or inf in row 30"),
    ("thesis_untuned", "synthetic_crawl", _cells(7, 10), "row 7: has 10 cells, header has"),
    ("thesis_tuned", "synthetic_trot", _time_repeats(12), "t: not strictly increasing in row 12"),
    ("thesis_untuned", "synthetic_crawl", _set("contact_RF", 4, "2"),
     "contact_RF: must be boolean (0 or 1), row 4"),
    ("estimator_untuned", "synthetic_crawl", _zero_gravity(3),
     "gravity_b: must be a non-zero direction vector, row 3"),
    ("thesis_untuned", "synthetic_crawl", lambda h, r: (h, r[:1]),
     "t: must have at least 2 samples, got 1"),
    ("thesis_untuned", "synthetic_crawl", _drop("t"), "t: missing column"),
]  # fmt: skip


@pytest.mark.parametrize("config,log_name,edit,message", MALFORMED)
def test_malformed_csv_exits_2_naming_the_column(
    build, csv_logs, tmp_path, config, log_name, edit, message
):
    bad = _mutate(csv_logs[log_name][0], tmp_path / "bad.csv", edit)
    out = tmp_path / "flags.csv"
    res = run_cpp(build.exe(config), bad, out)
    assert res.returncode == 2, res.stdout
    assert f"{bad}: {message}" in res.stderr
    assert res.stderr.count("\n") == 1 and not out.exists()
    with pytest.raises(InputError):  # Python's reader refuses it as well
        runtime.check_log(CONFIGS[config].det, logs.read_log(bad), str(bad))


def test_driver_refuses_bad_command_lines(build, csv_logs, tmp_path):
    exe = build.exe("thesis_untuned")
    path = csv_logs["synthetic_crawl"][0]
    res = run_cpp(exe, path, path)
    assert res.returncode == 2 and "is the input log" in res.stderr
    res = run_cpp(exe, tmp_path / "missing.csv", tmp_path / "o.csv")
    assert res.returncode == 2 and "missing.csv: cannot read CSV log" in res.stderr
    res = subprocess.run([str(exe), str(path)], capture_output=True, text=True)
    assert res.returncode == 2 and "usage: detect_csv" in res.stderr
    res = run_cpp(exe, path, tmp_path / "no" / "such" / "dir.csv")
    assert res.returncode == 2 and "cannot write" in res.stderr


def test_export_refuses_other_detectors(tmp_path):
    from jaxslip.detect import core

    det = registry.get("focchi_one_leg")
    cfg = runtime.make_config(det, core.make_params(det), 50.0)
    with pytest.raises(InputError, match="detector 'focchi_one_leg' is not exportable"):
        export_cpp.export(cfg, tmp_path, HYQ.chain)
    assert not list(tmp_path.iterdir())


def test_export_checks_its_arguments(tmp_path):
    cfg = CONFIGS["thesis_untuned"]
    chain = HYQ.chain
    with pytest.raises(InputError, match="chain: mass: must have shape"):
        export_cpp.export(cfg, tmp_path, chain._replace(mass=chain.mass[:3]))
    with pytest.raises(InputError, match="chain: com: must be finite"):
        export_cpp.export(cfg, tmp_path, chain._replace(com=chain.com * np.nan))
    with pytest.raises(InputError, match="gravity_mps2"):
        export_cpp.export(cfg, tmp_path, chain, gravity_mps2=0.0)
    with pytest.raises(InputError, match="foot_radius_m"):
        export_cpp.export(cfg, tmp_path, chain, foot_radius_m=-1.0)


def test_exported_constants_are_the_python_values(tmp_path):
    """The header holds the configs' doubles exactly, and gravity is both Python paths'."""
    from jaxslip.estimate import GRAVITY_MPS2

    assert GRAVITY_MPS2 == HYQ.gravity_mps2 == 9.81  # export's default
    cfg = CONFIGS["thesis_tuned"]
    header = export_cpp.header_source(cfg, HYQ.chain, foot_radius_m=0.02175)
    assert "@" not in header.replace("@param", "")  # every placeholder filled
    assert "/* eps_v */ {0.61, 0.47, 0.73, 0.52}" in header
    assert "/* lowpass */ false" in header and "kFootRadiusM = 0.02175;" in header
    assert "/* contact_f_min_n */ 42.5" in header
    k, k2 = kinematics._joint_skews(HYQ)
    assert f"/* joint_skew2 */ {export_cpp._array(k2)}" in header
    assert export_cpp.header_source(cfg, HYQ.chain, foot_radius_m=0.02175) == header
    tuned = export_cpp.header_source(CONFIGS["estimator_tuned"], HYQ.chain)
    assert "/* flag_gate */ true,\n    /* flag_fraction */ 0.55}" in tuned
    untuned = export_cpp.header_source(CONFIGS["estimator_untuned"], HYQ.chain)
    assert "/* flag_gate */ false,\n    /* flag_fraction */ 1.0}" in untuned


def test_cli_export(tmp_path, capsys):
    cfg_path = tmp_path / "tuned.json"
    runtime.save_config(CONFIGS["estimator_tuned"], cfg_path)
    out = tmp_path / "cpp"
    assert cli.main(["export", "--cpp", str(cfg_path), "--out", str(out)]) == 0
    assert "detect_csv.cpp" in capsys.readouterr().out
    header = (out / export_cpp.HEADER).read_text()
    assert header == export_cpp.header_source(
        runtime.load_config(cfg_path), HYQ.chain, foot_radius_m=0.02175
    )
    assert (out / export_cpp.DRIVER).read_bytes() == (
        export_cpp._TEMPLATES / export_cpp.DRIVER
    ).read_bytes()
    # user errors: exit 2, one line, no traceback
    clash = tmp_path / "clash"
    clash.mkdir()
    (clash / export_cpp.HEADER).write_text((cfg_path).read_text())
    cases = [
        (["--cpp", str(clash / export_cpp.HEADER), "--out", str(clash)], "of this command"),
        (["--cpp", str(cfg_path), "--out", str(cfg_path)], "is not a folder"),
        (["--cpp", str(tmp_path / "none.json"), "--out", str(out)], "cannot read config"),
        (["--cpp", str(cfg_path), "--out", str(tmp_path / "a" / "b")], "does not exist"),
    ]
    from jaxslip.detect import core

    det = registry.get("focchi_multi_leg")
    runtime.save_config(runtime.make_config(det, core.make_params(det), 50.0),
                        tmp_path / "focchi.json")  # fmt: skip
    cases.append((["--cpp", str(tmp_path / "focchi.json"), "--out", str(out)],
                  "not exportable"))  # fmt: skip
    for argv, message in cases:
        assert cli.main(["export", *argv]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1 and "Traceback" not in err
