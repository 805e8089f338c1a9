"""Sharding over devices: 2 CPU devices (a subprocess) give the unsharded results.

XLA reads ``--xla_force_host_platform_device_count`` once, before JAX starts,
and this test session runs on 1 device, so ``_sharded_run.py`` runs in its own
process with 2 CPU devices: it simulates a tiny dataset (3 rollouts in chunks
of 2: both chunks at once, one per device) and ``simulate_batch`` of 3
rollouts padded to 4, and computes the tuner's loss, gradient and a short
tune, and the sweep's metrics, both unsharded and sharded. Meanwhile this
process simulates the same dataset on its one device.

The datasets are equal bit for bit (each device runs the one-device program
on one chunk). Detector counts agree exactly; losses, gradients and rates to
float32 tolerance (sums may be reordered).
"""

import json
import os
import pathlib
import subprocess
import sys
import types

import numpy as np
import pytest
from _sharded_run import GRID, SIM

from jaxslip import cli, data, generate, sharding
from jaxslip.errors import InputError

HERE = pathlib.Path(__file__).parent
TIMEOUT_S = 900  # a loaded 2-core box; about 3 min when idle


@pytest.fixture(scope="module")
def sharded(tmp_path_factory):
    """Starts the 2-device run; yields a function that waits for its output."""
    out = tmp_path_factory.mktemp("sharded")
    env = {**os.environ, "JAX_PLATFORMS": "cpu",
           "XLA_FLAGS": (os.environ.get("XLA_FLAGS", "") +
                         " --xla_force_host_platform_device_count=2").strip()}  # fmt: skip
    log = open(out / "log.txt", "w")  # closed once the process has ended
    proc = subprocess.Popen(
        [sys.executable, str(HERE / "_sharded_run.py"), str(out)],
        env=env, stdout=log, stderr=subprocess.STDOUT, cwd=HERE.parent,
    )  # fmt: skip
    state = {}

    def wait():
        if "rc" not in state:
            try:
                state["rc"] = proc.wait(timeout=TIMEOUT_S)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
                log.close()
        text = (out / "log.txt").read_text()
        assert state["rc"] == 0, text[-4000:]
        return out, np.load(out / "results.npz"), json.loads((out / "info.json").read_text())

    yield wait
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    log.close()


def _pairs(res, prefix):
    names = sorted({k.rsplit(".", 1)[0] for k in res.files if k.startswith(prefix)})
    assert names, prefix
    return [(n, res[n + ".one"], res[n + ".two"]) for n in names]


@pytest.mark.slow
@pytest.mark.timeout(TIMEOUT_S + 60)
def test_simulate_same_rollouts_on_two_devices(sharded, tmp_path):
    manifest = generate.generate_dataset(tmp_path / "one", **SIM)  # this process: 1 device
    out, _, info = sharded()
    one = data.load_rollouts(tmp_path / "one")
    two = data.load_rollouts(out / "sim")
    assert manifest["device"]["devices_used"] == 1 and info["sim_device"]["devices_used"] == 2
    assert data.load_manifest(out / "sim")["device"]["device_ids"] == [0, 1]
    assert set(one) == set(two) and two["q"].shape == (3, 60, 12)
    for k in sorted(one):
        np.testing.assert_array_equal(two[k], one[k], err_msg=k)
        assert two[k].dtype == one[k].dtype, k
    # simulate_batch pads 3 rollouts to 4 and drops the padding
    batch = np.load(out / "sim_batch.npz")
    for k in batch.files:
        if k != "t":
            assert batch[k].shape[0] == 3, k
            stored = batch[k].astype(np.float16) if k in data.STORED_HALF else batch[k]
            np.testing.assert_array_equal(stored.astype(batch[k].dtype), one[k], err_msg=k)


@pytest.mark.slow
@pytest.mark.timeout(TIMEOUT_S + 60)
def test_tuner_loss_gradient_and_tune_sharded_equal_unsharded(sharded):
    _, res, info = sharded()
    for name, a, b in _pairs(res, "tune_best_step") + _pairs(res, "tune_val_f1"):
        np.testing.assert_array_equal(b, a, err_msg=name)
    # one loss and gradient: float32 reordering of sums only; the tuned values go through
    # 4 Adam steps and a percentile of the signals at the result, which accumulate those
    # differences: 1e-4 (measured 6e-5 on one calibrated ε_v, 2026-12-14).
    for prefix, rtol in (("loss", 2e-5), ("grad", 2e-5), ("tune_", 1e-4)):
        for name, a, b in _pairs(res, prefix):
            np.testing.assert_allclose(b, a, rtol=rtol, atol=1e-6, err_msg=name)
    assert np.abs(res["grad.one"]).max() > 1e-4  # a gradient worth comparing
    assert res["tune_val_f1.one"].max() > 0.1  # and a tune that detects something
    assert info["tune"]["devices_used"] == 2 and info["tune"]["device_ids"] == [0, 1]


@pytest.mark.slow
@pytest.mark.timeout(TIMEOUT_S + 60)
def test_sweep_sharded_equal_unsharded(sharded):
    _, res, info = sharded()
    for name, a, b in _pairs(res, "sweep_"):
        if name.endswith(("_tp", "_fp", "_fn", "_n_events")):
            np.testing.assert_array_equal(b, a, err_msg=name)
        else:
            np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-6, err_msg=name)
    assert res["sweep_calibrated_tp.one"].sum() > 0
    # jaxslip sweep --devices 2: the "calibrated" case, as CSV rows (point-major, bins inner)
    rows = info["sweep_results"]
    n_points = int(np.prod([len(v) for v in GRID.values()]))
    assert len(rows["f1"]) == n_points * res["sweep_calibrated_f1.one"].shape[1]
    np.testing.assert_allclose(
        rows["f1"], res["sweep_calibrated_f1.one"].reshape(-1), rtol=1e-5, atol=1e-6
    )
    (run,) = info["sweep"]["runs"]
    assert run["device"]["devices_used"] == 2 and run["blocks_computed"] == [0]


def test_mesh_helpers_and_padding():
    mesh = sharding.rollout_mesh()
    assert mesh.axis_names == (sharding.AXIS,)
    assert mesh.devices.size == len(sharding.local_devices())
    assert sharding.rollout_mesh(mesh) is mesh and sharding.rollout_mesh(1).devices.size == 1
    assert sharding.padded_size(5, sharding.rollout_mesh(1)) == 5
    assert sharding.padded_size(5, types.SimpleNamespace(devices=np.zeros(2))) == 6
    x = {"a": np.arange(6).reshape(3, 2), "b": np.arange(3)}
    p = sharding.pad_rollouts(x, 5)
    np.testing.assert_array_equal(p["b"], [0, 1, 2, 0, 0])
    np.testing.assert_array_equal(p["a"][3:], [[0, 1], [0, 1]])
    assert sharding.pad_rollouts(x, 3)["a"] is x["a"]
    with pytest.raises(InputError, match="devices"):
        sharding.local_devices(len(sharding.local_devices()) + 1)
    info = data.device_info(mesh)
    assert info["devices_used"] == mesh.devices.size and info["process_count"] == 1


def test_cli_too_many_devices_exits_2(tmp_path, capsys):
    from _tune_data import write_dataset

    d = tmp_path / "d"
    write_dataset(d, seed=0, rollouts=2, samples=200)
    n = str(len(sharding.local_devices()) + 1)
    rc = cli.main(["sweep", "--data", str(d), "--out", str(tmp_path / "s"), "--devices", n])
    err = capsys.readouterr().err
    assert rc == 2 and "devices: asked for" in err and err.count("\n") == 1
    rc = cli.main(["tune", "--data", str(d), "--out", str(tmp_path / "t.json"), "--devices", n])
    assert rc == 2 and "devices: asked for" in capsys.readouterr().err
