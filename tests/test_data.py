"""Output-file helpers of ``jaxslip.data``: atomic writes, standard JSON, output checks."""

import json
import math
import os
import re

import numpy as np
import pytest

from jaxslip import data
from jaxslip.errors import InputError


def test_write_json_numpy_values_and_none(tmp_path):
    path = tmp_path / "a.json"
    data.write_json(path, {"x": np.float32(1.5), "n": np.int64(3), "v": np.arange(3), "u": None})
    assert json.loads(path.read_text()) == {"x": 1.5, "n": 3, "v": [0, 1, 2], "u": None}
    assert os.listdir(tmp_path) == ["a.json"]


@pytest.mark.parametrize(
    "obj, where",
    [
        ({"metrics": {"f1": math.nan}}, "metrics.f1"),
        ({"per_leg": [1.0, -math.inf]}, "per_leg[1]"),
        ({"x": np.float32("nan")}, "x"),
        ({"eps": np.array([[0.1, np.inf]])}, "eps[0][1]"),
    ],
)
def test_write_json_refuses_nan_and_inf(tmp_path, obj, where):
    path = tmp_path / "b.json"
    with pytest.raises(ValueError, match=re.escape(f"b.json: {where} is ")):
        data.write_json(path, obj)
    assert os.listdir(tmp_path) == []  # nothing written, no temp file left


def test_writable_file(tmp_path):
    assert data.writable_file(str(tmp_path / "o.npz"), "--out") == str(tmp_path / "o.npz")
    with pytest.raises(InputError, match="--out.*does not exist"):
        data.writable_file(tmp_path / "missing" / "o.npz", "--out")
    with pytest.raises(InputError, match="--json.*is a folder"):
        data.writable_file(tmp_path, "--json")


def test_atomic_write_bytes_leaves_nothing_on_error(tmp_path):
    def fail(f):
        f.write(b"partial")
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        data.atomic_write_bytes(str(tmp_path / "c.bin"), fail)
    assert os.listdir(tmp_path) == []
