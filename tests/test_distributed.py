"""Several processes as one job (``jax.distributed``): two CPU processes give one process's results.

``_distributed_run.py`` runs ``simulate`` (4 rollouts x 0.3 s, 2 chunks: one
per process), a resume from the state a killed job leaves, ``tune`` and
``sweep``, once as a job of two processes on localhost (``--coordinator
localhost:PORT``, gloo collectives, one CPU device each) and once alone; the
job starts once the process alone has simulated, so that its simulate loads the
programs from the test run's compilation cache (``conftest.py``). The datasets
are equal bit for bit (each chunk is simulated by one process, on the program
one device runs); the tuned config, its history and the sweep's CSV equal the
one-process run to float32 rounding (the job splits the rollout axis over 2
devices). Every subprocess has a timeout. The rest (flag checks, chunk
ownership, the manifest's wait, merge) runs in this process, without a job.
"""

import csv
import json
import os
import pathlib
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from _tune_data import write_dataset

from jaxslip import cli, data, generate, sharding
from jaxslip.errors import InputError

HERE = pathlib.Path(__file__).parent
TIMEOUT_S = 900  # three processes on a loaded 2-core box: about 4 min; 2 when idle


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Starts the job of two and the process alone; yields a function that waits for them."""
    root = tmp_path_factory.mktemp("distributed")
    synth = root / "synth"
    write_dataset(synth, seed=3, rollouts=8, samples=1000)
    port = str(_free_port())
    path = os.pathsep.join([str(HERE.parent), os.environ.get("PYTHONPATH", "")])
    # the test run's compilation cache (conftest): the job's simulate loads the programs
    # the process alone compiled for its simulate
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": path}
    procs = {}
    for name, extra in (("alone", []), ("job", [port, "0"]), ("job1", [port, "1"])):
        if name == "job":  # once the process alone has simulated (or ended)
            t0 = time.monotonic()
            while not (root / "alone" / "rc_alone.json").exists() and time.monotonic() < t0 + 600:
                if procs["alone"][0].poll() is not None:
                    break
                time.sleep(0.2)
        out = root / ("job" if name.startswith("job") else name)
        out.mkdir(exist_ok=True)
        log = open(root / f"{name}.log", "w")  # closed once the process has ended
        cmd = [sys.executable, str(HERE / "_distributed_run.py"), str(out), str(synth), *extra]
        procs[name] = (subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                        cwd=HERE.parent), log)  # fmt: skip
    state = {}

    def wait():
        if not state:
            for name, (proc, log) in procs.items():
                try:
                    state[name] = proc.wait(timeout=TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    state[name] = "timed out"
                finally:
                    if proc.poll() is None:
                        proc.kill()
                        proc.wait()
                    log.close()
        logs = {n: (root / f"{n}.log").read_text(errors="replace") for n in procs}
        for name, rc in state.items():
            assert rc == 0, f"{name}: {rc}\n" + logs[name][-4000:]
        return root / "job", root / "alone", logs

    yield wait
    for proc, log in procs.values():
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()


def _output(log: str, step: str) -> str:
    """What one step of ``_distributed_run.py`` printed (its line ``== STEP`` ends it)."""
    return log.split(f"== {step}:")[0].rsplit("== ", 1)[-1]


def _same_dataset(a: pathlib.Path, b: pathlib.Path) -> None:
    one, two = data.load_rollouts(a), data.load_rollouts(b)
    assert sorted(one) == sorted(two)
    for k in one:
        np.testing.assert_array_equal(one[k], two[k], err_msg=k)  # bit for bit
    ma, mb = data.load_manifest(a), data.load_manifest(b)
    assert mb["complete"] and ma["chunks"] == mb["chunks"] and ma["keys"] == mb["keys"]
    assert ma["counts"] == mb["counts"] == {"rollouts": 4, "valid": 4, "invalid": 0}
    assert data._identity(ma) == data._identity(mb)


@pytest.mark.slow
@pytest.mark.timeout(TIMEOUT_S + 120)
def test_two_processes_simulate_one_dataset_bit_for_bit(runs):
    job, alone, logs = runs()
    _same_dataset(alone / "sim", job / "sim")
    manifest = data.load_manifest(job / "sim")
    assert manifest["device"]["process_count"] == 2 and manifest["device"]["process_index"] == 0
    # every process says what it owns: chunk c is process c mod 2's
    assert "process 0 of 2: simulates chunks 0 (rollouts 0-1 of 4)" in logs["job"]
    assert "process 1 of 2: simulates chunks 1 (rollouts 2-3 of 4)" in logs["job1"]
    assert "process" not in _output(logs["alone"], "simulate")  # alone: nothing new printed


@pytest.mark.slow
@pytest.mark.timeout(TIMEOUT_S + 120)
def test_a_job_killed_mid_simulate_resumes(runs):
    """Chunk 1 lost, manifest incomplete, a stray temporary file: the rerun redoes chunk 1 only."""
    job, alone, _ = runs()
    _same_dataset(alone / "sim", job / "resume")
    for name in (data.chunk_name(0), data.MANIFEST):
        assert (job / "resume" / name).exists()
    # chunk 0 was kept (copied with its time stamp, never rewritten); chunk 1 is new
    kept = (job / "resume" / data.chunk_name(0)).stat().st_mtime_ns
    assert kept == (job / "sim" / data.chunk_name(0)).stat().st_mtime_ns
    assert (job / "resume" / data.chunk_name(1)).stat().st_mtime_ns > kept


@pytest.mark.slow
@pytest.mark.timeout(TIMEOUT_S + 120)
def test_two_processes_tune_the_config_one_process_tunes(runs):
    job, alone, logs = runs()
    one = json.loads((alone / "tuned.json").read_text())
    two = json.loads((job / "tuned.json").read_text())
    assert one["detector"] == two["detector"] == "focchi_one_leg"
    for name, value in one["params"].items():
        np.testing.assert_allclose(two["params"][name], value, rtol=2e-6, err_msg=name)
    t1, t2 = one["provenance"]["tuner"], two["provenance"]["tuner"]
    assert t1["best_step"] == t2["best_step"] > 0 and t1["steps_run"] == t2["steps_run"]
    m1, m2 = one["provenance"]["validation_metrics"], two["provenance"]["validation_metrics"]
    assert m1["f1"] > 0 and (m1["tp"], m1["fp"], m1["fn"]) == (m2["tp"], m2["fp"], m2["fn"])
    assert two["provenance"]["device"]["devices_used"] == 2  # the job's mesh: both processes
    assert "wrote" in _output(logs["job"], "tune")
    assert "wrote" not in _output(logs["job1"], "tune")  # process 0 writes


def _csv(path):
    with open(path, newline="") as f:
        return list(csv.reader(f))


@pytest.mark.slow
@pytest.mark.timeout(TIMEOUT_S + 120)
def test_two_processes_sweep_the_csv_one_process_sweeps(runs):
    job, alone, logs = runs()
    one, two = _csv(alone / "sweep" / "results.csv"), _csv(job / "sweep" / "results.csv")
    assert one[0] == two[0] and len(one) == len(two) == 1 + 4 * 3
    for r1, r2 in zip(one[1:], two[1:], strict=True):
        assert r1[:8] == r2[:8]  # point, parameters, factor, bin, rollouts
        # metrics, 6 significant digits; the pooled calibration sums float32 over two
        # processes in another order (seen: 53.5 vs 53.4993, 1.3e-5 relative)
        for a, b in zip(r1[8:], r2[8:], strict=True):
            assert (a == b == "") or float(a) == pytest.approx(float(b), rel=1e-4, abs=1e-9)
    assert any(float(r[8]) > 0 for r in one[1:] if r[8])  # some F1 above 0
    prov = json.loads((job / "sweep" / "provenance.json").read_text())
    assert [r["device"]["process_count"] for r in prov["runs"]] == [2]  # written once
    assert "process 1 of 2: evaluates every grid block" in logs["job1"]


def test_process_flags_are_checked_before_anything_runs(tmp_path, capsys):
    base = ["simulate", "--scenario", "random", "--out", str(tmp_path / "d")]
    bad = {
        ("--num-processes", "2", "--process-id", "0"): "--coordinator: is needed",
        ("--coordinator", "localhost:1234", "--num-processes", "2"): "--process-id: is needed",
        ("--coordinator", "localhost:1234", "--num-processes", "2", "--process-id", "2"):
            "--process-id: must be in 0..1",
        ("--coordinator", "localhost", "--num-processes", "2", "--process-id", "0"):
            "--coordinator: expected HOST:PORT",
        ("--coordinator", "h:70000", "--num-processes", "2", "--process-id", "0"):
            "--coordinator: expected HOST:PORT",
    }  # fmt: skip
    for flags, message in bad.items():
        assert cli.main(base + list(flags)) == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / "d").exists()
    for command in (["tune", "--data", "x", "--out", "y"], ["sweep", "--data", "x", "--out", "y"]):
        assert cli.main(command + ["--num-processes", "2"]) == 2
        assert "--coordinator: is needed" in capsys.readouterr().err


def test_one_process_settings_do_not_start_a_job():
    assert sharding.check_processes(None, None, None) is False
    assert sharding.check_processes("localhost:1", 1, 0) is False  # a job of one
    assert sharding.check_processes("[::1]:8476", 4, 3) is True
    if sharding.cluster_size() == 1:  # no flags, no launcher: one process, as before
        assert sharding.initialize() == (0, 1)


def test_launchers_jax_detects():
    slurm = {"SLURM_JOB_ID": "7", "SLURM_STEP_NODELIST": "n[1-2]", "SLURM_PROCID": "0",
             "SLURM_LOCALID": "0"}  # fmt: skip
    assert sharding.cluster_size({}) == 1
    assert sharding.cluster_size(slurm | {"SLURM_NTASKS": "4"}) == 4
    assert sharding.cluster_size(slurm | {"SLURM_NTASKS": "1"}) == 1
    # an sbatch script outside srun has no step
    no_step = {k: v for k, v in slurm.items() if k != "SLURM_STEP_NODELIST"}
    assert sharding.cluster_size(no_step | {"SLURM_NTASKS": "4"}) == 1
    ompi = {"OMPI_MCA_orte_hnp_uri": "1.2.3.4", "OMPI_COMM_WORLD_SIZE": "3"}
    assert sharding.cluster_size(ompi) == 3


def test_chunks_are_shared_out_by_one_rule():
    shares = [generate.chunk_share(11, 2, k, 3) for k in range(3)]
    assert shares[1] == [(1, 2, 4), (4, 8, 10)]
    assert shares[2][-1] == (5, 10, 11)  # the short last chunk
    chunks = sorted(c for share in shares for c, _, _ in share)
    assert chunks == list(range(6))  # every chunk once, none twice
    rows = sorted(r for share in shares for _, a, b in share for r in range(a, b))
    assert rows == list(range(11))
    assert generate.chunk_share(3, 2, 2, 4) == []  # more processes than chunks
    assert sharding.owned(5) == list(range(5))  # alone: everything


def test_process_0_waits_for_every_chunk_then_gives_up_by_name(tmp_path):
    write_dataset(tmp_path / "src", rollouts=4, samples=50, chunk=2)
    head = {k: v for k, v in data.load_manifest(tmp_path / "src").items()
            if k not in ("chunks", "counts", "keys", "complete", "format_version")}  # fmt: skip
    lead = data.DatasetWriter(tmp_path / "d", head, shared=True, lead=True)
    other = data.DatasetWriter(tmp_path / "d", head, shared=True, lead=False)
    chunk0 = next(data.iter_chunks(tmp_path / "src"))
    lead.write_chunk(0, chunk0)
    assert json.loads((tmp_path / "d" / data.MANIFEST).read_text())["chunks"] == []
    assert lead.has_chunk(0) and other.has_chunk(0) and not other.has_chunk(1)
    with pytest.raises(InputError, match="chunk_00001.npz: 1 of 2 chunks still missing"):
        lead.finish(n_chunks=2, wait_s=0.3)
    with pytest.raises(InputError, match="chunk_00001.npz"):
        other.wait_complete(2, wait_s=0.3)
    chunk1 = list(data.iter_chunks(tmp_path / "src"))[1]
    other.write_chunk(1, chunk1)
    manifest = lead.finish(n_chunks=2, wait_s=0.3)
    assert manifest["complete"]
    assert manifest["chunks"] == data.load_manifest(tmp_path / "src")["chunks"]
    assert other.wait_complete(2, wait_s=0.3)["counts"] == manifest["counts"]
    for k, v in data.load_rollouts(tmp_path / "src").items():
        np.testing.assert_array_equal(data.load_rollouts(tmp_path / "d")[k], v)


def test_merge_links_datasets_of_other_seeds(tmp_path, capsys):
    for seed in (1, 2):
        write_dataset(tmp_path / f"s{seed}", seed=seed, rollouts=3, samples=60, chunk=2)
    out = tmp_path / "merged"
    assert cli.main(["merge", str(tmp_path / "s1"), str(tmp_path / "s2"), "--out", str(out)]) == 0
    assert "6 rollouts" in capsys.readouterr().out
    merged = data.load_rollouts(out)
    parts = [data.load_rollouts(tmp_path / f"s{seed}") for seed in (1, 2)]
    for k, v in merged.items():
        want = parts[0][k] if k == "t" else np.concatenate([p[k] for p in parts])
        np.testing.assert_array_equal(v, want, err_msg=k)
    np.testing.assert_array_equal(merged["rollout_index"], [0, 1, 2, 0, 1, 2])  # kept, per seed
    manifest = data.load_manifest(out)
    assert manifest["seed"] is None and [s["seed"] for s in manifest["sources"]] == [1, 2]
    assert [c["source"]["seed"] for c in manifest["chunks"]] == [1, 1, 2, 2]
    assert manifest["counts"]["rollouts"] == 6 and manifest["complete"]
    for c in manifest["chunks"]:  # no copies: the inputs' files themselves
        src = pathlib.Path(c["source"]["dataset"]) / c["source"]["file"]
        assert c["link"] == "hard" and os.path.samefile(out / c["file"], src)
    # a merged dataset merges again; a seed twice is refused
    write_dataset(tmp_path / "s4", seed=4, rollouts=2, samples=60, chunk=2)
    again = data.merge([out, tmp_path / "s4"], tmp_path / "m2")
    assert [s["seed"] for s in again["sources"]] == [1, 2, 4] and again["counts"]["rollouts"] == 8
    with pytest.raises(InputError, match="seed: seed 1 is also in"):
        data.merge([out, tmp_path / "s1"], tmp_path / "m3")
    assert not (tmp_path / "m3").exists()


def test_merge_refuses_a_mismatch_by_name_and_never_overwrites(tmp_path, capsys):
    write_dataset(tmp_path / "a", seed=1, rollouts=2, samples=60, chunk=2)
    write_dataset(tmp_path / "b", seed=2, rollouts=2, samples=80, chunk=2)  # other seconds
    write_dataset(tmp_path / "c", seed=3, rollouts=2, samples=60, chunk=2)
    manifest = json.loads((tmp_path / "c" / data.MANIFEST).read_text())
    manifest["config"] = {"batch_rollouts": 8}
    (tmp_path / "c" / data.MANIFEST).write_text(json.dumps(manifest))
    a, b, c = (str(tmp_path / n) for n in "abc")
    cases = {(a, b): "b/manifest.json: seconds: differs", (a, c): "config.batch_rollouts: differs"}
    for inputs, message in cases.items():
        assert cli.main(["merge", *inputs, "--out", str(tmp_path / "m")]) == 2
        assert message in capsys.readouterr().err
    assert cli.main(["merge", a, c, "--out", a]) == 2  # an input as the output
    assert "is the input" in capsys.readouterr().err
    (tmp_path / "m").mkdir()
    assert cli.main(["merge", a, c, "--out", str(tmp_path / "m")]) == 2
    assert "exists" in capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == ["a", "b", "c", "m"]  # no stray temporary folder
