"""Reading a CSV robot log.

CSV format: one header row of column names, then one row per sample, comma
separated, numbers only. Column names (``jaxslip.schema.csv_columns``; LEG in
LF RF LH RH, AXIS in x y z, JOINT in HAA HFE KFE, the joint roles whatever
the robot calls them): ``t``; ``foot_pos_b_LEG_AXIS`` ... (e.g.
``foot_vel_des_b_RH_z``); ``q_LEG_JOINT``, ``qd_LEG_JOINT``, ``q_des_LEG_JOINT``,
``qd_des_LEG_JOINT``, ``tau_LEG_JOINT`` (e.g. ``q_LF_HAA``); ``contact_LEG`` (0
or 1); ``gravity_b_AXIS``, ``imu_gyro_b_AXIS``, ``imu_acc_b_AXIS``;
``base_quat_w_w`` ... ``base_quat_w_z``. Each array is all of its columns or
none.
"""

import os

import numpy as np

from jaxslip import schema
from jaxslip.logs.normalize import normalize_log
from jaxslip.logs.validate import _fail

CSV_KEYS = tuple(schema.LOG_KEYS)
_CSV_NAMES = frozenset(c for key in ("t", *CSV_KEYS) for c in schema.csv_columns(key))


def csv_columns(name: str) -> list[str]:
    """CSV column names of log array ``name`` (e.g. ``csv_columns("q")``)."""
    return schema.csv_columns(name)


def read_csv(path: str | os.PathLike, robot=None, contact_f_min: float | None = None,
             notes: list | None = None) -> dict:  # fmt: skip
    """Reads a CSV robot log with the column names of the module docstring."""
    source = os.fspath(path)
    try:
        with open(source, encoding="utf-8") as f:
            header = f.readline().strip()
            lines = f.read().splitlines()
    except (OSError, UnicodeDecodeError) as err:
        _fail(source, None, f"cannot read CSV log: {getattr(err, 'strerror', None) or err}")
    if not header:
        _fail(source, None, "empty CSV file (expected a header row)")
    names = [c.strip() for c in header.split(",")]
    if len(set(names)) != len(names):
        dup = next(c for c in names if names.count(c) > 1)
        _fail(source, dup, "duplicate column")
    rows, line_numbers = [], []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        line_numbers.append(i + 2)
        cells = line.split(",")
        if len(cells) != len(names):
            _fail(source, f"row {i + 2}", f"has {len(cells)} cells, header has {len(names)}")
        try:
            rows.append([float(c) if c.strip() else np.nan for c in cells])
        except ValueError:
            bad = next(j for j, c in enumerate(cells) if not _is_float(c))
            _fail(source, names[bad], f"not a number in row {i + 2}: {cells[bad].strip()!r}")
    data = np.asarray(rows, dtype=np.float64).reshape(len(rows), len(names))
    known = [j for j, c in enumerate(names) if c in _CSV_NAMES]
    if not np.all(np.isfinite(data[:, known])):
        r, k = np.argwhere(~np.isfinite(data[:, known]))[0]
        j = known[k]
        what = (
            "an empty cell"
            if not lines[line_numbers[r] - 2].split(",")[j].strip()
            else "NaN or inf"
        )
        _fail(source, names[j], f"{what} in row {line_numbers[r]} (sample {r})")
    col = {c: j for j, c in enumerate(names)}
    raw = {}
    for key in ("t", *CSV_KEYS):
        cols = csv_columns(key)
        present = [c in col for c in cols]
        if not any(present):
            continue
        if not all(present):
            _fail(source, cols[present.index(False)], f"missing column (needed for {key})")
        arr = data[:, [col[c] for c in cols]]
        raw[key] = arr[:, 0] if key == "t" else arr.reshape((len(rows),) + schema.shape(key))
    return normalize_log(raw, source, robot, contact_f_min, notes)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return bool(not text.strip())
    return True
