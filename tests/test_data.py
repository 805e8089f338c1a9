"""Output-file helpers of ``jaxslip.data``: atomic writes, standard JSON, output checks."""

import json
import math
import os
import re

import numpy as np
import pytest

from jaxslip import data, files
from jaxslip.errors import InputError


def test_write_json_numpy_values_and_none(tmp_path):
    path = tmp_path / "a.json"
    files.write_json(path, {"x": np.float32(1.5), "n": np.int64(3), "v": np.arange(3), "u": None})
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
        files.write_json(path, obj)
    assert os.listdir(tmp_path) == []  # nothing written, no temp file left


def test_writable_file(tmp_path):
    assert files.writable_file(str(tmp_path / "o.npz"), "--out") == str(tmp_path / "o.npz")
    with pytest.raises(InputError, match="--out.*does not exist"):
        files.writable_file(tmp_path / "missing" / "o.npz", "--out")
    with pytest.raises(InputError, match="--json.*is a folder"):
        files.writable_file(tmp_path, "--json")


def test_atomic_write_bytes_leaves_nothing_on_error(tmp_path):
    def fail(f):
        f.write(b"partial")
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        files.atomic_write_bytes(str(tmp_path / "c.bin"), fail)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_atomic_write_bytes_gives_the_usual_file_mode(tmp_path, monkeypatch, umask):
    """Not mkstemp's 0600: the mode open() would give, 0666 less the umask (0644 by default)."""
    monkeypatch.setattr(files, "_UMASK", umask)
    files.atomic_write_bytes(tmp_path / "m.bin", lambda f: f.write(b"x"))
    assert (tmp_path / "m.bin").stat().st_mode & 0o777 == 0o666 & ~umask
    files.write_json(tmp_path / "m.json", {"a": 1})
    assert (tmp_path / "m.json").stat().st_mode & 0o777 == 0o666 & ~umask


def test_umask_is_the_process_umask():
    old = os.umask(0o022)
    os.umask(old)
    assert files._read_umask() == old


def _chunk(first, n, t=5, with_gait=True):
    rng = np.random.default_rng(first)
    arrays = {
        "t": np.arange(t) * 1e-3,
        "valid": np.ones(n, bool),
        "rollout_index": np.arange(first, first + n),
        "q": rng.normal(size=(n, t, 12)).astype(np.float32),
    }
    if with_gait:
        arrays["gait"] = np.array(["crawl", "trot"] * n, "<U5")[:n]
    return arrays


HEADER = {"scenario": "random", "seed": 0, "rollouts": 5, "seconds": 0.005, "config": {}}


def test_manifest_lists_keys_and_gait_round_trips(tmp_path):
    w = data.DatasetWriter(tmp_path, HEADER)
    w.write_chunk(0, _chunk(0, 3))
    w.write_chunk(1, _chunk(3, 2))
    manifest = w.finish()
    assert manifest["keys"] == ["gait", "q", "rollout_index", "t", "valid"]
    assert data.load_manifest(tmp_path)["keys"] == manifest["keys"]
    out = data.load_rollouts(tmp_path)
    assert out["gait"].dtype == np.dtype("<U5") and out["gait"].shape == (5,)
    assert out["gait"].tolist() == ["crawl", "trot", "crawl", "crawl", "trot"]
    assert out["q"].shape == (5, 5, 12)
    for f in tmp_path.iterdir():
        assert f.stat().st_mode & 0o777 == 0o666 & ~files._UMASK, f


def test_a_dataset_never_mixes_layouts(tmp_path):
    w = data.DatasetWriter(tmp_path, HEADER)
    w.write_chunk(0, _chunk(0, 3))
    # a resumed run (new writer on the same directory) with other keys is refused
    w = data.DatasetWriter(tmp_path, HEADER)
    with pytest.raises(InputError, match="keys"):
        w.write_chunk(1, _chunk(3, 2, with_gait=False))
    assert not (tmp_path / data.chunk_name(1)).exists()


def test_old_dataset_without_gait_and_keys_loads(tmp_path):
    """Datasets written before ``gait`` and ``keys`` (format 1, no such entries) still load."""
    arrays = _chunk(0, 2, with_gait=False)
    np.savez(tmp_path / data.chunk_name(0), **arrays)
    manifest = {
        "format_version": 1,
        **HEADER,
        "complete": True,
        "counts": {"rollouts": 2, "valid": 2, "invalid": 0},
        "chunks": [{"index": 0, "file": data.chunk_name(0), "rollouts": 2, "first_rollout": 0,
                    "valid": 2}],
    }  # fmt: skip
    (tmp_path / data.MANIFEST).write_text(json.dumps(manifest))
    out = data.load_rollouts(tmp_path)  # with the feet its joints give (data.DERIVED)
    assert sorted(out) == ["foot_pos_b", "q", "rollout_index", "t", "valid"]
    np.testing.assert_array_equal(out["q"], arrays["q"])
    assert out["foot_pos_b"].shape == (2, arrays["q"].shape[1], 4, 3)
    # resuming it with the new writer keeps its layout
    w = data.DatasetWriter(tmp_path, HEADER)
    assert w.keys is None  # no keys recorded: the next chunk sets them


def test_memory_dataset_loads_like_a_directory(tmp_path):
    w = data.DatasetWriter(tmp_path, HEADER)
    w.write_chunk(0, _chunk(0, 3))
    manifest = w.finish()
    on_disk = data.load_rollouts(tmp_path)
    mem = data.MemoryDataset(manifest, on_disk, name="<test>")
    assert data.load_manifest(mem) is manifest
    sub = data.load_rollouts(mem, ["q"])
    assert sorted(sub) == ["q", "rollout_index", "t", "valid"]
    np.testing.assert_array_equal(sub["q"], data.load_rollouts(tmp_path, ["q"])["q"])
    with pytest.raises(InputError, match="<test>.*tau.*no such array"):
        data.load_rollouts(mem, ["tau"])
    assert data.describe(mem) == "<test>" == str(mem)
    assert data.describe(tmp_path) == os.path.join(str(tmp_path), "chunk_*.npz")
    assert data.manifest_location(mem) == "<test>"
    assert data.manifest_location(tmp_path) == str((tmp_path / data.MANIFEST).resolve())
    assert "keys=" in repr(mem) and "array(" not in repr(mem)
