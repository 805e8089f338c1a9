"""Simulation to tuning on the device (issue 31): rollouts reduced where they were simulated.

``generate.Simulation`` hands each chunk's records, still on the device, to the
reduction the tuner, the evaluation and the sweep read (``dataset.reduce_simulation``):
the same ``Loaded`` as the dataset the simulation writes, so the same tuned config and
the same metrics, with nothing of the records on the host. Also the data checks that
stop a tune on data the detector cannot read (``pipeline.check_contact``,
``check_found_any``).
"""

import jax
import numpy as np
import pytest

from jaxslip import data, generate
from jaxslip.detect import runtime
from jaxslip.errors import InputError
from jaxslip.tune import dataset, pipeline, tuner

# test_simulate's batch and time chunk (the same compiled rollout); two chunks, the last short
JOB = dict(scenario="random", rollouts=6, seconds=0.5, seed=3, batch=4, chunk_steps=250)
TUNER = tuner.TunerConfig(steps=10, eval_every=5, batch_rollouts=2)
INPUTS = (
    "foot_pos_b",
    "foot_vel_b",
    "foot_pos_des_b",
    "foot_vel_des_b",
    "imu_gyro_b",
    dataset.RATIO,
)


@pytest.fixture(scope="module")
def job():
    return generate.SimJob.make(**JOB)


@pytest.fixture(scope="module")
def folder(job, tmp_path_factory):
    out = tmp_path_factory.mktemp("on_device") / "data"
    generate.write_job(job, out)
    return out


def test_reduced_on_the_device_equals_the_dataset_loaded(job, folder):
    steps = []
    sim = generate.Simulation(job, lambda done, total: steps.append((done, total)))
    on_device = dataset.reduce_simulation(sim, INPUTS, extra_keys=("tau",))
    loaded = dataset.load(folder, INPUTS, extra_keys=("tau",))
    assert isinstance(on_device.batch.log["foot_vel_b"], jax.Array)  # never on the host
    assert isinstance(loaded.batch.log["foot_vel_b"], np.ndarray)
    for k in (*INPUTS, "contact"):
        np.testing.assert_array_equal(np.asarray(on_device.batch.log[k]), loaded.batch.log[k], k)
    np.testing.assert_array_equal(np.asarray(on_device.batch.stance), loaded.batch.stance)
    np.testing.assert_array_equal(np.asarray(on_device.batch.label), loaded.batch.label)
    np.testing.assert_array_equal(np.asarray(on_device.extra["tau"]), loaded.extra["tau"])
    np.testing.assert_array_equal(on_device.rollout_index, loaded.rollout_index)
    assert on_device.n_invalid == loaded.n_invalid
    for k, v in loaded.factors.items():  # means: the device sums in its own order
        if k == "gait":
            np.testing.assert_array_equal(on_device.factors[k], v)
        else:
            np.testing.assert_allclose(on_device.factors[k], v, rtol=1e-6, err_msg=k)
    m = data.load_manifest(folder)
    assert on_device.manifest["counts"] == m["counts"] and on_device.manifest["in_memory"]
    assert data.source_identity(generate.Simulation(job)) == data.source_identity(
        data.MemoryDataset(m, {})
    )  # the dataset's identity: scenario, seed, config, ...
    assert steps[-1] == (3000, 3000)  # progress: every rollout's every step


def test_tune_and_evaluate_on_the_device_equal_the_dataset_path(job, folder, tmp_path):
    kw = dict(config=TUNER, grid=None, allow_zero_f1=True)
    a = pipeline.tune_dataset(str(folder), str(tmp_path / "a.json"), **kw)
    b = pipeline.tune_dataset(generate.Simulation(job), str(tmp_path / "b.json"), **kw)
    pa, pb = a["tuned"]["params"], b["tuned"]["params"]
    assert pa.keys() == pb.keys()
    for k in pa:
        np.testing.assert_allclose(pb[k], pa[k], rtol=1e-6, err_msg=k)
    assert a["history"]["val_f1"] == b["history"]["val_f1"]
    np.testing.assert_allclose(b["history"]["loss"], a["history"]["loss"], rtol=1e-6)
    assert a["tuned"]["contact"] == b["tuned"]["contact"]
    cfg = runtime.load_config(tmp_path / "b.json")
    assert cfg.provenance["data"]["manifest"].startswith("<hyq random simulated on the device")
    ea = pipeline.evaluate_dataset(str(tmp_path / "a.json"), str(folder))
    eb = pipeline.evaluate_dataset(str(tmp_path / "a.json"), generate.Simulation(job))
    for k in ("f1", "event_recall", "false_alarms_stance_per_min", "swing_flag_fraction"):
        assert ea[k] == eb[k], k


def test_tune_refuses_torques_the_legs_do_not_carry(folder, tmp_path):
    """Warp on a GPU once recorded |tau| p99 2.5 Nm for MJX's 103 Nm: no stance, F1 0."""
    arrays = data.load_rollouts(folder)
    arrays["tau"] = arrays["tau"] * 0.02
    bad = data.MemoryDataset(data.load_manifest(folder), arrays, "<tau x 0.02>")
    with pytest.raises(
        InputError,
        match=r"tau.*agrees with the true contact in only [0-9.]+ % "
        r"of stance samples \(at least 50 % expected\)",
    ):
        pipeline.tune_dataset(bad, str(tmp_path / "x.json"), config=TUNER, grid=None)
    assert not (tmp_path / "x.json").exists()
