"""Damaged datasets (issue 30): every reader refuses a damaged chunk by name; a resume repairs it.

One tiny dataset is simulated once for the module (``jaxslip simulate``, two chunks of one
rollout each) and copied for every case; each case damages chunk 1 (the second), or its
manifest entry, in one way.
"""

import json
import re
import shutil
import zipfile

import numpy as np
import pytest

from jaxslip import cli, data, files, generate
from jaxslip.errors import InputError

SIMULATE = ["simulate", "--scenario", "crawl-one", "--rollouts", "2", "--batch", "1",
            "--seconds", "0.5", "--seed", "7"]  # fmt: skip
DAMAGED = data.chunk_name(1)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """The intact dataset: (folder, {chunk file: its bytes})."""
    out = tmp_path_factory.mktemp("integrity") / "sim"
    assert cli.main(SIMULATE + ["--out", str(out)]) == 0
    return out, {p.name: p.read_bytes() for p in out.glob("chunk_*.npz")}


def _member_data(path, key):
    """(start, end) byte offsets of array ``key``'s ``.npy`` bytes in a chunk file."""
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo(f"{key}.npy")
    with open(path, "rb") as f:
        f.seek(info.header_offset + 26)
        name_len, extra_len = np.frombuffer(f.read(4), "<u2")
    start = info.header_offset + 30 + int(name_len) + int(extra_len)
    return start, start + info.compress_size


def _edit_manifest(folder, edit):
    path = folder / data.MANIFEST
    manifest = json.loads(path.read_text())
    edit(manifest)
    path.write_text(json.dumps(manifest))


def _truncate(folder):
    chunk = folder / DAMAGED
    chunk.write_bytes(chunk.read_bytes()[:-1000])


def _flip_byte(folder):
    """A byte of the time axis ``t`` (every reader reads it) flipped."""
    chunk = folder / DAMAGED
    raw = bytearray(chunk.read_bytes())
    raw[_member_data(chunk, "t")[1] - 3] ^= 0x40
    chunk.write_bytes(bytes(raw))


def _zero_length(folder):
    (folder / DAMAGED).write_bytes(b"")


def _not_a_zip(folder):
    """Bytes of the right size that are no zip archive (``np.load`` would try to unpickle them)."""
    chunk = folder / DAMAGED
    size = chunk.stat().st_size
    chunk.write_bytes((b"\x80\x04not a zip archive" * size)[:size])


def _missing(folder):
    (folder / DAMAGED).unlink()


def _other_dataset(folder):
    """A whole, valid chunk of another dataset: same keys, shapes and size, other values."""
    with np.load(folder / DAMAGED) as npz:  # as stored (read_chunk widens float16)
        arrays = {k: npz[k] for k in npz.files}
    arrays["q"] = arrays["q"] + np.float32(1e-3)
    files.atomic_write_bytes(folder / DAMAGED, lambda f: data._save_chunk(f, arrays))


def _size_mismatch(folder):
    _edit_manifest(folder, lambda m: m["chunks"][1].update(bytes=m["chunks"][1]["bytes"] + 8))


def _old_manifest(manifest):
    for entry in manifest["chunks"]:
        for key in ("bytes", data.DIGEST, "crc32"):
            del entry[key]


def _old_manifest_truncated(folder):
    _edit_manifest(folder, _old_manifest)
    _truncate(folder)


CORRUPTIONS = {  # name: (damage, what the message says)
    "truncated": (_truncate, "the manifest records"),
    "flipped byte": (_flip_byte, "CRC-32"),
    "zero length": (_zero_length, "empty chunk file"),
    "not a zip": (_not_a_zip, "not a whole .npz (zip) archive"),
    "missing": (_missing, "chunk file missing"),
    "other dataset's chunk": (_other_dataset, "CRC-32"),
    "manifest size mismatch": (_size_mismatch, "the manifest records"),
    "old manifest, truncated": (_old_manifest_truncated, "not a whole .npz (zip) archive"),
}


@pytest.fixture(params=list(CORRUPTIONS))
def damaged(request, dataset, tmp_path):
    """A copy of the dataset with chunk 1 damaged: (folder, what the message says)."""
    folder = tmp_path / "sim"
    shutil.copytree(dataset[0], folder)
    damage, message = CORRUPTIONS[request.param]
    damage(folder)
    return folder, message


def _assert_one_line(err: str, folder, message: str, command: str):
    """stderr: the progress bar (tune), then one line naming the chunk; no traceback."""
    assert "Traceback" not in err and err.endswith("\n"), err
    lines = [line for line in err.splitlines() if "error" in line.lower()]
    assert len(lines) == 1 and err.splitlines()[-1] == lines[0], err
    assert lines[0].startswith(f"jaxslip {command}: error: {folder / DAMAGED}: "), err
    assert message in lines[0] and "rerun the jaxslip simulate command" in lines[0], err


def test_load_rollouts_refuses_the_damaged_chunk(damaged):
    folder, message = damaged
    with pytest.raises(InputError, match=re.escape(message)) as err:
        data.load_rollouts(folder)
    assert err.value.source == str(folder / DAMAGED)
    assert "rerun the jaxslip simulate command" in err.value.problem
    with pytest.raises(InputError) as err:  # only some arrays: refused all the same
        data.load_rollouts(folder, ["foot_vel_b"])
    assert err.value.source == str(folder / DAMAGED)


def test_cli_evaluate_refuses_the_damaged_chunk(damaged, tmp_path, capsys):
    folder, message = damaged
    out = tmp_path / "metrics.json"
    argv = ["evaluate", "--config", "hyq", "--data", str(folder), "--json", str(out)]
    assert cli.main(argv) == 2
    _assert_one_line(capsys.readouterr().err, folder, message, "evaluate")
    assert not out.exists()


def test_cli_tune_refuses_the_damaged_chunk(damaged, tmp_path, capsys):
    folder, message = damaged
    out = tmp_path / "tuned.json"
    argv = ["tune", "--data", str(folder), "--out", str(out), "--steps", "1", "--contact", "true"]
    assert cli.main(argv) == 2
    _assert_one_line(capsys.readouterr().err, folder, message, "tune")
    assert not out.exists()


def test_the_intact_copy_loads_and_verifies(dataset, tmp_path):
    """The same readers on an undamaged copy: the cases above fail for the damage alone."""
    folder = tmp_path / "sim"
    shutil.copytree(dataset[0], folder)
    manifest = data.load_manifest(folder)
    for entry in manifest["chunks"]:
        chunk = folder / entry["file"]
        assert entry["bytes"] == chunk.stat().st_size
        assert entry[data.DIGEST] == data.file_digest(chunk)
        assert sorted(entry["crc32"]) == manifest["keys"]
        data.verify_chunk(chunk, entry, manifest["keys"])
    assert data.load_rollouts(folder)["valid"].shape == (2,)
    # an older manifest (no sizes, checksums or CRC-32s) still loads
    _edit_manifest(folder, _old_manifest)
    assert data.load_rollouts(folder, ["q"])["q"].shape[0] == 2


RESUMES = {  # damage: what the resume says of the chunk (the whole file's checksum first)
    "truncated": "the manifest records",
    "flipped byte": f"{data.DIGEST} checksum differs",
    "old manifest, truncated": "not a whole .npz (zip) archive",
}


@pytest.mark.parametrize("case", list(RESUMES))
def test_simulate_resume_regenerates_the_damaged_chunk(case, dataset, tmp_path, monkeypatch):
    """Rerunning the same ``jaxslip simulate`` writes the damaged chunk again, bit for bit."""
    folder = tmp_path / "sim"
    shutil.copytree(dataset[0], folder)
    CORRUPTIONS[case][0](folder)
    message = RESUMES[case]
    kept = (folder / data.chunk_name(0)).stat().st_mtime_ns
    returned = []  # what generate.write_job returned to the CLI
    run = generate.write_job

    def recorded(*args, **kwargs):
        returned.append(run(*args, **kwargs))
        return returned[-1]

    monkeypatch.setattr(generate, "write_job", recorded)
    assert cli.main(SIMULATE + ["--out", str(folder)]) == 0
    for name, raw in dataset[1].items():
        assert (folder / name).read_bytes() == raw, name  # the same bytes as the first run
    assert (folder / data.chunk_name(0)).stat().st_mtime_ns == kept  # the intact one kept
    (record,) = returned[0]["regenerated"]
    assert record["index"] == 1 and record["file"] == DAMAGED and message in record["problem"]
    manifest = data.load_manifest(folder)
    assert manifest["complete"] and "regenerated" not in manifest
    assert all(data.DIGEST in c for c in manifest["chunks"])  # an older manifest's too, now
    data.load_rollouts(folder)
    # a second rerun finds nothing to repair
    assert cli.main(SIMULATE + ["--out", str(folder)]) == 0
    assert returned[1]["regenerated"] == []
