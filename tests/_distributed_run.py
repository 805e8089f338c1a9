"""One process of a jaxslip job; tests/test_distributed.py starts two of them, and one alone.

Run as ``python tests/_distributed_run.py OUT SYNTH [PORT K]``: with PORT and K
this is process K of a job of two (``--coordinator localhost:PORT
--num-processes 2 --process-id K`` on every command), without them one
process alone. Through ``jaxslip.cli.main``, in this one process (one
``jax.distributed`` start, compiled programs shared between the steps):

1. ``simulate`` (``SIM``) into ``OUT/sim``;
2. the state a job killed mid-simulate leaves (``OUT/resume``: the dataset
   without chunk 1, its manifest incomplete, a stray temporary file), then the
   same ``simulate`` into it again: a resume;
3. ``tune`` (``TUNE``) on the synthetic dataset ``SYNTH`` into ``OUT/tuned.json``;
4. ``sweep`` (``SWEEP``) on ``SYNTH`` into ``OUT/sweep``.

Each command's exit status goes to ``OUT/rc_K.json``; stdout is the log.
"""

import json
import os
import pathlib
import shutil
import sys
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("JAXSLIP_CACHE_DIR", "off")  # run by hand; the tests pass theirs

from jaxslip import cli, data, files  # noqa: E402

# 4 rollouts x 0.3 s in 2 chunks of 2 (one per process)
SIM = ["simulate", "--scenario", "random", "--rollouts", "4", "--seconds", "0.3", "--seed", "5",
       "--batch", "2"]  # fmt: skip
# a detector that compiles fast; the sweep's thesis detector calibrates ε_v over both processes
TUNE = ["tune", "--detector", "focchi_one_leg", "--contact", "true", "--steps", "6",
        "--eval-every", "2", "--batch-rollouts", "4", "--lr", "0.1"]  # fmt: skip
SWEEP = ["sweep", "--contact", "true", "--margin", "0.2,0.5", "--eps-p", "0,0.004",
         "--factors", "gait", "--block", "2"]  # fmt: skip


def killed_state(src: pathlib.Path, dst: pathlib.Path) -> None:
    """``dst``: what a job killed after chunk 0 leaves of ``src`` (made aside, then renamed)."""
    tmp = dst.with_name(dst.name + ".tmp")
    shutil.copytree(src, tmp)
    (tmp / data.chunk_name(1)).unlink()
    (tmp / f".{data.chunk_name(1)}.x1y2z3.tmp").write_bytes(b"half a chunk")
    manifest = json.loads((tmp / data.MANIFEST).read_text())
    manifest.update(complete=False, chunks=[c for c in manifest["chunks"] if c["index"] == 0])
    files.write_json(tmp / data.MANIFEST, manifest)
    os.rename(tmp, dst)


def main(out: pathlib.Path, synth: pathlib.Path, port: str | None, k: str | None) -> int:
    job = [] if port is None else ["--coordinator", f"localhost:{port}", "--num-processes", "2",
                                   "--process-id", k]  # fmt: skip
    lead = k in (None, "0")
    rc = {}

    def run(name, argv):
        t0 = time.perf_counter()
        rc[name] = cli.main(argv + job)
        print(f"== {name}: exit {rc[name]} in {time.perf_counter() - t0:.1f} s", flush=True)
        (out / f"rc_{k or 'alone'}.json").write_text(json.dumps(rc))
        return rc[name]

    if run("simulate", SIM + ["--out", str(out / "sim")]) != 0:
        return 1
    if lead:
        killed_state(out / "sim", out / "resume")
    else:  # process 0 prepares it; a shared folder, as on a cluster
        while not (out / "resume" / data.MANIFEST).exists():
            time.sleep(0.05)
    if run("resume", SIM + ["--out", str(out / "resume")]) != 0:
        return 1
    if run("tune", TUNE + ["--data", str(synth), "--out", str(out / "tuned.json")]) != 0:
        return 1
    return run("sweep", SWEEP + ["--data", str(synth), "--out", str(out / "sweep")])


if __name__ == "__main__":
    args = sys.argv[1:]
    sys.exit(main(pathlib.Path(args[0]), pathlib.Path(args[1]), *(args[2:] + [None, None])[:2]))
