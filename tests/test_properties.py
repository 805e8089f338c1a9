"""Property tests of the log readers and the config loader (issue 30).

The rule: bad input raises ``jaxslip.errors.InputError`` naming the file (the CLI
turns it into one line and exit status 2) — never another exception, never a
hang, never a silently wrong answer (a NaN in what a read returns, a direction
that is not a unit vector, a value that differs from the file's) — and the input
file is never modified. Hypothesis runs derandomized and without an example
database, so a run is repeatable (its ``.hypothesis/`` cache ignores itself in
git); JAXSLIP_PROPERTY_SCALE=10 runs ten times the examples. Nothing here compiles
MJX (the cases that read joint-level logs compile the small kinematics and contact
kernels once).
"""

import copy
import hashlib
import io
import json
import math
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from _detect_data import synthetic_log, with_imu
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxslip import configs, logs, robots, schema
from jaxslip.detect import runtime
from jaxslip.errors import InputError

HYQ = robots.load("hyq")
N = 16
#: Examples per property × this (CI: 1, the file in ~25 s of one core).
SCALE = float(os.environ.get("JAXSLIP_PROPERTY_SCALE", "1"))


def _n(examples: int) -> int:
    return max(1, round(examples * SCALE))


SETTINGS = {
    "deadline": None,
    "derandomize": True,
    "database": None,
    "suppress_health_check": [HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
}
#: Magnitudes that break naive arithmetic: overflow of squares and sums, subnormals.
EXTREMES = (1e308, -1e308, 1e200, -1e160, 1e30, 1e-160, 1e-300, 5e-324, 0.0, -0.0)
DIRECTION_KEYS = ("gravity_b", "base_quat_w")
DIRECTIONS = tuple(f"{k}_" for k in DIRECTION_KEYS)


def _base_log() -> dict:
    """A small valid NPZ log with every key a reader knows (foot, joint, IMU, contact)."""
    rng = np.random.default_rng(30)
    log = with_imu(synthetic_log(rng, n=N, slip=(4, 9)), rng)
    del log["label"]
    q = HYQ.q_nominal + rng.normal(0, 0.05, (N, 12))
    log.update(q=q, qd=rng.normal(0, 0.3, (N, 12)), q_des=q + rng.normal(0, 0.01, (N, 12)),
               qd_des=rng.normal(0, 0.3, (N, 12)), tau=rng.normal(0, 40.0, (N, 12)))  # fmt: skip
    log["stance_planned"] = log["contact"].copy()
    log["robot"] = np.asarray("hyq")
    return log


BASE = _base_log()
NUMERIC_KEYS = tuple(k for k in BASE if k != "robot")


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("properties")


def _digest(path) -> str:
    path = Path(path)
    if path.is_dir():
        return "".join(_digest(p) + p.name for p in sorted(path.iterdir()))
    return hashlib.sha256(path.read_bytes()).hexdigest()


#: Messages are one line (``InputError`` folds a wrapped library message's newlines).
ONE_LINE_MESSAGES = True


def _check_error(err: InputError, path) -> None:
    assert err.source == os.fspath(path), err
    assert str(err) and "Traceback" not in str(err), err
    assert "np.float64(" not in str(err), err
    assert not ONE_LINE_MESSAGES or "\n" not in str(err), err


def _read(path, **kwargs):
    """``read_log(path)``: the log, or None after an InputError; the file is left as it was."""
    before = _digest(path)
    try:
        out = logs.read_log(path, robot=HYQ, **kwargs)
    except InputError as err:
        _check_error(err, path)
        out = None
    assert _digest(path) == before, "the reader modified its input"
    if out is not None:
        _check_log(out)
    return out


def _check_log(out: dict) -> None:
    """What a successful read returns: finite numbers, consistent shapes, unit directions."""
    t = out["t"]
    assert t.dtype == np.float64 and t.ndim == 1 and t.shape[0] >= 2
    assert np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)
    for key, value in out.items():
        if key == "robot":
            continue
        value = np.asarray(value)
        assert value.dtype.kind in "fb", (key, value.dtype)
        assert value.shape[:1] == t.shape, (key, value.shape)
        if key in schema.LOG_KEYS:
            assert value.shape[1:] == schema.shape(key), (key, value.shape)
        assert np.all(np.isfinite(value)), f"{key}: NaN or inf in a successful read"
    for key in DIRECTION_KEYS:
        if key in out:
            norm = np.linalg.norm(out[key], axis=-1)
            assert np.allclose(norm, 1.0, atol=1e-6), f"{key}: not unit vectors ({norm.min():g})"


# ----------------------------------------------------------------------------- random bytes


@pytest.mark.parametrize("suffix", [".npz", ".csv", ".bag"])
@settings(max_examples=_n(60), **SETTINGS)
@given(data=st.binary(max_size=2000))
def test_random_bytes_are_an_input_error_or_a_log(workdir, suffix, data):
    path = workdir / f"random{suffix}"
    path.write_bytes(data)
    _read(path)


def _npz_bytes(log: dict, compressed: bool) -> bytes:
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **log)
    return buf.getvalue()


PLAIN_NPZ = _npz_bytes(BASE, compressed=False)
COMPRESSED_NPZ = _npz_bytes(BASE, compressed=True)


def _corrupt(raw: bytes, data) -> bytes:
    """``raw`` with a few bytes overwritten, inserted or cut off (drawn by hypothesis)."""
    out = bytearray(raw)
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(out) - 1))
        out[i] = data.draw(st.integers(0, 255))
    if data.draw(st.booleans()):
        out = out[: data.draw(st.integers(0, len(out)))]
    return bytes(out)


@settings(max_examples=_n(80), **SETTINGS)
@given(data=st.data())
def test_corrupted_plain_npz_is_an_input_error_or_a_log(workdir, data):
    path = workdir / "corrupt.npz"
    path.write_bytes(_corrupt(PLAIN_NPZ, data))
    _read(path)


@settings(max_examples=_n(80), **SETTINGS)
@given(data=st.data())
def test_corrupted_compressed_npz_is_an_input_error_or_a_log(workdir, data):
    path = workdir / "corrupt_z.npz"
    path.write_bytes(_corrupt(COMPRESSED_NPZ, data))
    _read(path)


def test_npy_content_under_an_npz_name_is_an_input_error(workdir):
    buf = io.BytesIO()
    np.save(buf, BASE["t"])
    path = workdir / "really_npy.npz"
    path.write_bytes(buf.getvalue())
    assert _read(path) is None


def test_npz_member_with_a_huge_shape_is_an_input_error(workdir):
    header = b"{'descr': '<f8', 'fortran_order': False, 'shape': (10000000000000,), }"
    header += b" " * (117 - len(header)) + b"\n"
    npy = b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header + bytes(64)
    path = workdir / "huge.npz"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("t.npy", npy)
    assert _read(path) is None


def test_log_messages_format_numbers_plainly(workdir):
    path = workdir / "t_back.npz"
    np.savez(path, **{**BASE, "t": BASE["t"][::-1].copy()})
    with pytest.raises(InputError) as err:
        logs.read_log(path, robot=HYQ)
    _check_error(err.value, path)


# ----------------------------------------------------------------------------- NPZ perturbed


def _shape_change(arr: np.ndarray, how: int) -> np.ndarray:
    if how == 0:
        return arr[:-1]
    if how == 1:
        return np.concatenate([arr, arr[-1:]])
    if how == 2:
        return arr[..., None]
    if how == 3:
        return arr.reshape(arr.shape[0], -1)[:, :-1] if arr.ndim > 1 else arr[None]
    if how == 4:
        return arr.T.copy() if arr.ndim > 1 else np.stack([arr, arr])
    return arr.ravel() if arr.ndim > 1 else arr[:1]


#: Perturbation kind -> whether every example of it must be an InputError.
KINDS = {
    "nan_inf": True,
    "shape": True,
    "empty": True,
    "strings": True,
    "object": True,
    "structured": True,
    "time_order": True,
    "numeric_dtype": False,
    "extreme": False,
    "extreme_direction": False,
    "missing": False,
    "extra": False,
    "robot_name": False,
}
NEEDS_JAX = ("contact", "foot_pos_b", "foot_vel_b", "foot_pos_des_b", "foot_vel_des_b")


def _perturb(kind: str, data) -> tuple[dict, str | None]:
    """``BASE`` with one array perturbed by ``kind``; returns (log, the key perturbed)."""
    log = dict(BASE)
    keys = tuple(k for k in NUMERIC_KEYS if k not in DIRECTION_KEYS)
    if kind == "extreme_direction":
        keys = DIRECTION_KEYS
    if kind == "time_order":
        keys = ("t",)
    elif kind == "missing":
        keys = tuple(BASE)
    elif kind in ("extra", "robot_name"):
        keys = ("robot",)
    key = data.draw(st.sampled_from(keys), label="key")
    arr = np.asarray(log[key])
    if kind == "nan_inf":
        bad = arr.astype(np.float64)
        idx = tuple(data.draw(st.integers(0, s - 1)) for s in bad.shape)
        bad[idx] = data.draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        log[key] = bad
    elif kind == "shape":
        log[key] = _shape_change(arr, data.draw(st.integers(0, 5)))
    elif kind == "empty":
        log[key] = data.draw(st.sampled_from([np.zeros((0,) + arr.shape[1:]), np.array([])]))
    elif kind == "strings":
        log[key] = arr.astype(data.draw(st.sampled_from(["U8", "S8"])))
    elif kind == "object":
        log[key] = np.array([None] * arr.shape[0], dtype=object)
    elif kind == "structured":
        log[key] = np.zeros(arr.shape[0], dtype=[("a", "f8"), ("b", "i4")])
    elif kind == "time_order":
        t = arr.copy()
        i = data.draw(st.integers(0, N - 2))
        how = data.draw(st.sampled_from(["swap", "duplicate", "reverse", "constant"]))
        if how == "swap":
            t[i], t[i + 1] = t[i + 1], t[i]
        elif how == "duplicate":
            t[i + 1] = t[i]
        elif how == "reverse":
            t = t[::-1].copy()
        else:
            t[:] = t[i]
        log[key] = t
    elif kind == "numeric_dtype":
        dtype = data.draw(st.sampled_from(["i1", "i8", "u1", "f2", "f4", "bool", "c16"]))
        log[key] = arr.astype(dtype)
    elif kind in ("extreme", "extreme_direction"):
        value = data.draw(
            st.sampled_from(EXTREMES) | st.floats(allow_nan=False, allow_infinity=False)
        )
        bad = arr.astype(np.float64)
        where = data.draw(st.sampled_from(["element", "row", "all"]))
        if where == "element":
            bad[tuple(data.draw(st.integers(0, s - 1)) for s in bad.shape)] = value
        elif where == "row":
            bad[data.draw(st.integers(0, N - 1))] *= value
        else:
            bad *= value
        log[key] = bad
    elif kind == "missing":
        del log[key]
    elif kind == "extra":
        name = data.draw(st.from_regex(r"[a-z][a-z0-9_]{0,12}", fullmatch=True))
        if name in BASE or name in schema.LOG_KEYS:
            name = "x_" + name
        log[name] = data.draw(st.sampled_from([np.zeros(3), np.arange(N * 2.0), np.array(7)]))
        key = name
    elif kind == "robot_name":
        names = [np.asarray("go1"), np.asarray(""), np.zeros(2), np.asarray(3.0), np.asarray(["a"])]
        log[key] = data.draw(st.sampled_from(names))
    return log, key


def _check_unperturbed(raw: dict, out: dict, key: str | None) -> None:
    """Arrays the perturbation did not touch are read exactly as written."""
    for k, value in raw.items():
        if k in (key, "robot", *DIRECTION_KEYS) or k not in out:
            continue
        np.testing.assert_array_equal(out[k], value, err_msg=f"{k} changed by reading")


def _npz_property(kind: str, workdir, data) -> None:
    log, key = _perturb(kind, data)
    path = workdir / f"{kind}.npz"
    np.savez(path, **log)
    out = _read(path)
    if KINDS[kind]:
        assert out is None, f"{kind} of {key}: read without an InputError"
    if out is not None:
        _check_unperturbed(log, out, key)
    if kind == "extra" and np.asarray(log[key]).dtype != object:
        assert out is not None, "an extra numeric array must not make a log unreadable"


@pytest.mark.parametrize(
    "kind", [k for k in KINDS if k not in ("numeric_dtype", "extreme_direction")]
)
@settings(max_examples=_n(25), **SETTINGS)
@given(data=st.data())
def test_perturbed_npz_log_is_an_input_error_or_a_finite_read(workdir, kind, data):
    _npz_property(kind, workdir, data)


@settings(max_examples=_n(10), **SETTINGS)
@given(data=st.data())
def test_complex_arrays_are_an_input_error(workdir, data):
    key = data.draw(st.sampled_from(NUMERIC_KEYS))
    log = {**BASE, key: BASE[key] + 1j}
    path = workdir / "complex.npz"
    np.savez(path, **log)
    assert _read(path) is None, f"complex {key} was read"


@pytest.mark.parametrize(
    "t",
    [
        pytest.param((np.arange(N) * 1_000_000).astype("timedelta64[ns]"), id="1kHz-ns"),
        pytest.param(np.arange(N).astype("timedelta64[ms]"), id="1kHz-ms"),
        pytest.param((np.arange(N) * 10).astype("timedelta64[ms]"), id="100Hz-ms"),
        pytest.param(np.arange(N).astype("timedelta64[s]"), id="1Hz-s"),
    ],
)
def test_timedelta_time_stamps_are_read_in_their_unit_or_refused(workdir, t):
    path = workdir / "t_timedelta.npz"
    np.savez(path, **{**BASE, "t": t})
    out = _read(path)
    if out is not None:
        np.testing.assert_allclose(out["t"], t / np.timedelta64(1, "s"), rtol=1e-12)


@settings(max_examples=_n(25), **SETTINGS)
@given(data=st.data())
def test_npz_of_another_numeric_dtype_is_an_input_error_or_a_finite_read(workdir, data):
    log, key = _perturb("numeric_dtype", data)
    if np.iscomplexobj(log[key]):  # a zero imaginary part: either answer is right
        log[key] = log[key].real.astype(np.float64) + 0j
    path = workdir / "dtype.npz"
    np.savez(path, **log)
    _read(path)


@settings(max_examples=_n(25), **SETTINGS)
@given(data=st.data())
def test_extreme_directions_are_an_input_error_or_unit_vectors(workdir, data):
    _npz_property("extreme_direction", workdir, data)


@pytest.mark.parametrize(
    "acc",
    [
        pytest.param(
            np.tile([0.0, 0.0, 1e308], (N, 1)) * np.where(np.arange(N) % 2, 1, -1)[:, None],
            id="huge",
        ),
        pytest.param(np.zeros((N, 3)), id="zero"),
        pytest.param(np.tile([0.0, 0.0, 1e-200], (N, 1)), id="tiny"),
    ],
)
def test_gravity_from_the_accelerometer_alone_is_a_unit_vector(workdir, acc):
    log = {k: v for k, v in BASE.items() if k not in ("gravity_b", "base_quat_w", "imu_gyro_b")}
    path = workdir / "acc_only.npz"
    np.savez(path, **{**log, "imu_acc_b": acc})
    _read(path)


@settings(max_examples=_n(10), **SETTINGS)
@given(
    key=st.sampled_from(("q", "qd", "tau")),
    value=st.sampled_from((1e300, -1e300, 1e30, 1e-300)),
    row=st.integers(0, N - 1),
)
def test_joint_level_log_with_extreme_values_is_an_input_error_or_a_finite_read(
    workdir, key, value, row
):
    """Kinematics and the contact estimate from torques on extreme joint values (JAX, CPU)."""
    log = {k: BASE[k] for k in ("t", "q", "qd", "tau", "robot")}
    bad = log[key].copy()
    bad[row] *= value
    path = workdir / "joints.npz"
    np.savez(path, **{**log, key: bad})
    _read(path)


# ----------------------------------------------------------------------------- CSV


def _csv_columns() -> tuple[list[str], list[np.ndarray]]:
    names, cols = [], []
    for key, value in BASE.items():
        if key == "robot":
            continue
        flat = np.asarray(value, np.float64).reshape(N, -1)
        for j, name in enumerate(logs.csv_columns(key)):
            names.append(name)
            cols.append(flat[:, j] if key != "t" else np.asarray(value, np.float64))
    return names, cols


CSV_NAMES, CSV_COLS = _csv_columns()


def _csv_text(names, rows) -> str:
    return "\n".join([",".join(names)] + [",".join(r) for r in rows]) + "\n"


def _csv_rows() -> list[list[str]]:
    return [[repr(float(c[k])) for c in CSV_COLS] for k in range(N)]


@settings(max_examples=_n(60), **SETTINGS)
@given(data=st.data())
def test_perturbed_csv_log_is_an_input_error_or_a_finite_read(workdir, data):
    names, rows = list(CSV_NAMES), _csv_rows()
    kind = data.draw(st.sampled_from(["delete", "duplicate", "cell", "no_header", "row"]))
    # cells of gravity_b and base_quat_w are left to test_extreme_directions_...
    columns = [i for i, c in enumerate(names) if kind != "cell" or not c.startswith(DIRECTIONS)]
    j = data.draw(st.sampled_from(columns))
    must_fail = False
    if kind == "delete":  # a column: its array is incomplete (or t is missing)
        del names[j]
        for r in rows:
            del r[j]
        must_fail = True
    elif kind == "duplicate":
        names.insert(j, names[j])
        for r in rows:
            r.insert(j, r[j])
        must_fail = True
    elif kind == "cell":
        k = data.draw(st.integers(0, N - 1))
        rows[k][j] = data.draw(
            st.text(max_size=12)
            | st.sampled_from(["nan", "inf", "-inf", "1e999", "", " ", "0x10", "1_0", "--1"])
            | st.floats().map(repr)
        )
    elif kind == "no_header":
        names = None
    else:  # a row deleted or duplicated (time stamps then stay increasing, or not)
        k = data.draw(st.integers(0, N - 1))
        rows.insert(k, list(rows[k])) if data.draw(st.booleans()) else rows.pop(k)
    text = "\n".join(",".join(r) for r in rows) + "\n" if names is None else _csv_text(names, rows)
    path = workdir / "perturbed.csv"
    path.write_text(text, encoding="utf-8", newline="")
    out = _read(path)
    if must_fail:
        assert out is None, f"{kind} of column {CSV_NAMES[j]}: read without an InputError"


@settings(max_examples=_n(40), **SETTINGS)
@given(text=st.text(alphabet=st.sampled_from("t,0123456789.e-+ \nnaif_qxyzLRFH"), max_size=300))
def test_csv_like_text_is_an_input_error_or_a_finite_read(workdir, text):
    path = workdir / "text.csv"
    path.write_text(text, encoding="utf-8", newline="")
    _read(path)


# ----------------------------------------------------------------------------- ROS bags


@settings(max_examples=_n(12), **SETTINGS)
@given(data=st.data())
def test_perturbed_ros1_bag_is_an_input_error_or_a_finite_read(workdir, data):
    from test_logs import write_bag

    raw = {k: BASE[k].copy() for k in ("t", "q", "qd", "tau")}
    names = list(HYQ.joint_names)
    kind = data.draw(st.sampled_from(["value", "time", "names"]))
    if kind == "value":
        key = data.draw(st.sampled_from(["q", "qd", "tau"]))
        k, j = data.draw(st.integers(0, N - 1)), data.draw(st.integers(0, 11))
        raw[key][k, j] = data.draw(st.sampled_from([math.nan, math.inf, 1e308, -1e30, 5e-324]))
    elif kind == "time":
        i = data.draw(st.integers(0, N - 2))
        raw["t"][i + 1] = raw["t"][i] - data.draw(st.sampled_from([0.0, 1e-3, 50.0]))
    else:
        j = data.draw(st.integers(0, 11))
        names[j] = data.draw(st.sampled_from(["", names[(j + 1) % 12], names[j].upper()]))
    path = write_bag(workdir / "perturbed.bag", raw, ros1=True, desired=False, names=names)
    out = _read(path)
    if kind == "value" and not np.isfinite(raw[key][k, j]):
        assert out is None, f"a non-finite {key} was read"
    path.unlink()


# ----------------------------------------------------------------------------- ROS2 bag folder


@settings(max_examples=_n(15), **SETTINGS)
@given(metadata=st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_ros2_bag_folder_with_random_metadata_is_an_input_error(workdir, metadata):
    folder = workdir / "bag2"
    folder.mkdir(exist_ok=True)
    (folder / "metadata.yaml").write_bytes(metadata)
    assert _read(folder) is None


@pytest.mark.parametrize("name", ["dir.npz", "dir.csv", "dir.json"])
def test_a_directory_is_an_input_error(workdir, name):
    folder = workdir / name
    folder.mkdir(exist_ok=True)
    if name.endswith(".json"):
        assert _load(folder) is None
    else:
        assert _read(folder) is None


# ----------------------------------------------------------------------------- configs


def _check_config(cfg: runtime.Config) -> None:
    """Every number a loaded config holds is finite, and it saves and loads back unchanged."""
    obj = cfg.to_json()

    def walk(value, where):
        if isinstance(value, dict):
            for k, v in value.items():
                walk(v, f"{where}.{k}")
        elif isinstance(value, list | tuple):
            for i, v in enumerate(value):
                walk(v, f"{where}[{i}]")
        elif isinstance(value, float | np.floating):
            assert math.isfinite(value), f"{where}: {value} in a loaded config"

    joints = obj.get("robot", {}).pop("joints", None)  # NaN where the file has none (old configs)
    walk(obj, "config")
    if joints is not None and not np.all(np.isnan(np.asarray(list(joints.values())))):
        walk(joints, "config.robot.joints")
    assert cfg.contact_f_min > 0 and math.isfinite(cfg.contact_f_min)


def _load(path):
    """``load_config(path)``: the config, or None after an InputError; the file is unchanged."""
    before = _digest(path)
    try:
        cfg = runtime.load_config(path)
    except InputError as err:
        _check_error(err, path)
        cfg = None
    assert _digest(path) == before, "the loader modified its input"
    if cfg is not None:
        _check_config(cfg)
    return cfg


def _round_trip(cfg, workdir) -> None:
    path = workdir / "saved.json"
    runtime.save_config(cfg, path)
    assert runtime.load_config(path).to_json() == json.loads(json.dumps(cfg.to_json()))


@settings(max_examples=_n(60), **SETTINGS)
@given(data=st.binary(max_size=500))
def test_random_bytes_as_a_config_are_an_input_error(workdir, data):
    path = workdir / "random.json"
    path.write_bytes(data)
    assert _load(path) is None


NUMBERS = (
    st.integers()
    | st.integers(min_value=-(10**400), max_value=10**400)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.sampled_from([1e308, -1e308, 5e-324, 0.0, 10**309])
)
JSON = st.recursive(
    st.none() | st.booleans() | NUMBERS | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner),
    max_leaves=20,
)


@settings(max_examples=_n(60), **SETTINGS)
@given(obj=JSON)
def test_random_json_as_a_config_is_an_input_error(workdir, obj):
    path = workdir / "random_json.json"
    path.write_text(json.dumps(obj), encoding="utf-8")  # NaN, Infinity: Python json reads them
    assert _load(path) is None


FIELDS = ("schema_version", "detector", "params", "contact_f_min", "contact", "provenance", "robot")


@settings(max_examples=_n(60), **SETTINGS)
@given(
    obj=st.fixed_dictionaries(
        {"schema_version": st.sampled_from([1, 2]) | JSON},
        optional={k: JSON | st.sampled_from(["estimator", "thesis"]) for k in FIELDS[1:]},
    )
)
def test_random_config_fields_are_an_input_error_or_a_finite_config(workdir, obj):
    path = workdir / "random_fields.json"
    path.write_text(json.dumps(obj), encoding="utf-8")
    _load(path)


SHIPPED = {name: json.loads((configs.SHIPPED_DIR / f"{name}.json").read_text())
           for name in configs.shipped()}  # fmt: skip


def _paths(obj, prefix=()):
    """Every (path, value) in a JSON tree; provenance only to depth 3 (it is mostly lists)."""
    yield prefix, obj
    if prefix[:1] == ("provenance",) and len(prefix) >= 3:
        return
    items = (
        obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    )
    for k, v in items:
        yield from _paths(v, (*prefix, k))


PATHS = {name: [p for p, _ in _paths(obj) if p] for name, obj in SHIPPED.items()}


def _mutate(obj, data):
    obj = copy.deepcopy(obj)
    path = data.draw(st.sampled_from(PATHS[data.draw(st.sampled_from(sorted(PATHS)))]))
    parent = obj
    for k in path[:-1]:
        parent = parent[k]
    last = path[-1]
    how = data.draw(st.sampled_from(["delete", "retype", "value", "extra", "wrap"]))
    if how == "delete":
        del parent[last]
    elif how == "retype":
        value = parent[last]
        scalar = not isinstance(value, dict | list)
        retyped = [str(value), [value], {"v": value}, None, bool(value) if scalar else 1.0]
        parent[last] = data.draw(st.sampled_from(retyped))
    elif how == "value":
        parent[last] = data.draw(JSON)
    elif how == "extra":
        target = parent[last] if isinstance(parent[last], dict) else parent
        if isinstance(target, dict):
            target[data.draw(st.text(min_size=1, max_size=8))] = data.draw(JSON)
        else:
            target.append(data.draw(JSON))
    else:  # a number or list element repeated, or a list shortened
        if isinstance(parent[last], list) and parent[last]:
            parent[last] = parent[last][:-1] if data.draw(st.booleans()) else parent[last] * 2
        else:
            parent[last] = data.draw(NUMBERS)
    return obj, path


@settings(max_examples=_n(150), **SETTINGS)
@given(data=st.data())
def test_mutated_shipped_config_is_an_input_error_or_a_finite_config(workdir, data):
    obj, where = _mutate(SHIPPED[data.draw(st.sampled_from(sorted(SHIPPED)))], data)
    path = workdir / "mutated.json"
    path.write_text(json.dumps(obj), encoding="utf-8")
    before = _digest(path)
    try:
        cfg = runtime.load_config(path)
    except InputError as err:
        _check_error(err, path)
        assert err.field, f"{where}: no field named in {err}"
        cfg = None
    assert _digest(path) == before
    if cfg is not None:
        _check_config(cfg)
        _round_trip(cfg, workdir)


@pytest.mark.parametrize(
    "text",
    [
        pytest.param("[" * 100_000 + "]" * 100_000, id="deep nesting"),
        pytest.param('{"schema_version": 2, "x": ' + "1" * 5000 + "}", id="5000-digit int"),
        pytest.param('{"schema_version": 2, "contact_f_min": 1e999}', id="1e999"),
        pytest.param('{"schema_version": NaN}', id="NaN"),
    ],
)
def test_pathological_json_is_an_input_error(workdir, text):
    path = workdir / "pathological.json"
    path.write_text(text, encoding="utf-8")
    assert _load(path) is None


@pytest.mark.parametrize(
    "where, value",
    [
        (("contact_f_min",), 10**400),
        (("params", "gate"), 10**400),
        (("params", "threshold_mps", 0), -(10**400)),
        (("contact", "f_on_n"), 10**400),
        (("robot", "chain", "mass", 0, 0), 10**400),
        (("robot", "mass_kg"), 10**400),
        (("provenance", "seed"), math.nan),
        (("provenance", "data", "seconds"), math.inf),
        (("params", "gate"), math.nan),
    ],
    ids=lambda x: ".".join(map(str, x)) if isinstance(x, tuple) else "huge" if x > 1 else str(x),
)
def test_huge_and_non_finite_numbers_name_the_field(workdir, where, value):
    obj = copy.deepcopy(SHIPPED["hyq"])
    parent = obj
    for k in where[:-1]:
        parent = parent[k]
    parent[where[-1]] = value
    path = workdir / "huge.json"
    path.write_text(json.dumps(obj), encoding="utf-8")
    with pytest.raises(InputError) as err:
        runtime.load_config(path)
    _check_error(err.value, path)
    assert err.value.field == ".".join(
        f"[{k}]" if isinstance(k, int) else k for k in where
    ).replace(".[", "["), err.value


def test_a_field_name_with_a_newline_gives_a_one_line_message(workdir):
    path = workdir / "newline.json"
    path.write_text(json.dumps({**SHIPPED["hyq"], "a\nb": 1}), encoding="utf-8")
    with pytest.raises(InputError) as err:
        runtime.load_config(path)
    assert "\n" not in str(err.value)


def test_a_config_without_joint_terms_saves_and_loads_back(workdir):
    obj = copy.deepcopy(SHIPPED["hyq"])
    del obj["contact"], obj["robot"]["joints"]
    path = workdir / "old.json"
    path.write_text(json.dumps(obj), encoding="utf-8")
    _round_trip(_load(path), workdir)
