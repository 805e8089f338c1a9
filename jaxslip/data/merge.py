"""Merging complete datasets of one scenario, robot and settings into one folder."""

import os
import pathlib

from jaxslip.data.chunks import DIGEST, _member_crcs, chunk_name, file_digest, verify_chunk
from jaxslip.data.manifest import MANIFEST, _identity, _read_manifest, versions
from jaxslip.errors import InputError
from jaxslip.files import write_json


def _merge_robot(manifest: dict):
    """A manifest's robot as merge compares it: without the joints' ``limits``.

    Recorded since 2026-12-24; the simulation does not depend on whether they are.
    """
    robot = manifest.get("robot")
    return {k: v for k, v in robot.items() if k != "limits"} if isinstance(robot, dict) else robot


# what datasets must share to be merged: everything that shapes a rollout but its seed
MERGE_FIELDS = ("format_version", "scenario", "seconds", "config", "labels", "robot", "keys")


def _difference(a, b, where: str) -> str | None:
    """The dotted path of the first place two JSON values differ, or None if equal."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            if k not in a or k not in b:
                return f"{where}.{k}"
            found = _difference(a[k], b[k], f"{where}.{k}")
            if found:
                return found
        return None
    return None if a == b else where


def _sources(directory: pathlib.Path, manifest: dict) -> list[dict]:
    """The simulated datasets a dataset consists of (itself, or a merged one's sources)."""
    if "sources" in manifest:
        return list(manifest["sources"])
    return [
        {
            "dataset": str(directory.resolve()),
            "seed": manifest.get("seed"),
            "rollouts": manifest["counts"]["rollouts"],
            "device": manifest.get("device"),
        }
    ]


def _link(src: pathlib.Path, dst: pathlib.Path) -> str:
    """A hard link ``dst`` to ``src`` where the filesystem allows, else a symbolic one."""
    try:
        os.link(src, dst)
        return "hard"
    except OSError:  # another filesystem, or one without hard links
        os.symlink(src.resolve(), dst)
        return "symbolic"


def merge(inputs: list[str | os.PathLike], out_dir: str | os.PathLike) -> dict:
    """Merges complete datasets of one scenario, robot and settings into a new dataset folder.

    Nothing is copied: each chunk of the merged folder is a hard link to an
    input's chunk file (the same bytes on disk; the merged folder stands
    alone, deleting an input leaves it whole), or a symbolic link to it where
    the folders are on different filesystems (then keep the inputs). Chunk
    files are never rewritten, so a link never changes under a reader.

    Rollouts are kept, not re-indexed: the merged dataset holds the inputs'
    chunks in input order, and each rollout keeps its ``rollout_index`` within
    its own seed; the manifest's ``sources`` lists the seeds (the datasets
    merged), each chunk entry its ``source`` dataset and seed, and
    ``first_rollout`` is the chunk's position in the merged dataset. Its
    ``seed`` is None (a merged dataset is no simulation of one seed, so
    ``simulate`` never resumes into it). A merged dataset merges again.

    Args:
      inputs: dataset folders (at least two, each complete).
      out_dir: the merged dataset's folder; must not exist. It is built beside
        itself under a temporary name, then renamed, so it appears whole.

    Returns:
      The merged dataset's manifest.

    Raises:
      InputError: fewer than two inputs, an input not a complete dataset or
        missing a chunk or holding a damaged one (``verify_chunk``), a field
        of ``MERGE_FIELDS`` that differs (naming it, e.g.
        ``config.batch_rollouts``), a seed in two inputs, ``out_dir`` existing
        or being an input.
    """
    if len(inputs) < 2:
        raise InputError("jaxslip merge", "DIR", f"needs two datasets or more, got {len(inputs)}")
    out = pathlib.Path(out_dir)
    for src in inputs:
        if os.path.realpath(src) == os.path.realpath(out):
            raise InputError("--out", None, f"{out} is an input; choose a new folder")
    if out.exists() or out.is_symlink():
        raise InputError("--out", None, f"{out} exists; merge writes a new folder")
    if not out.parent.is_dir():
        raise InputError("--out", None, f"folder {out.parent} does not exist")
    dirs = [pathlib.Path(d) for d in inputs]
    manifests = [_read_manifest(d) for d in dirs]
    first = _identity(manifests[0]) | {"robot": _merge_robot(manifests[0]),
                                       "keys": manifests[0].get("keys")}  # fmt: skip
    seeds: dict = {}
    for d, m in zip(dirs, manifests, strict=True):
        where = str(d / MANIFEST)
        if not m.get("complete"):
            why = "still being written, or interrupted: rerun its simulate command first"
            raise InputError(where, "complete", why)
        mine = _identity(m) | {"robot": _merge_robot(m), "keys": m.get("keys")}
        for field in MERGE_FIELDS:
            found = _difference(mine.get(field), first.get(field), field)
            if found:
                raise InputError(where, found, f"differs from {dirs[0] / MANIFEST}: only datasets "
                                 "of one scenario, robot and settings merge")  # fmt: skip
        for s in _sources(d, m):
            if s["seed"] in seeds:
                raise InputError(where, "seed", f"seed {s['seed']} is also in {seeds[s['seed']]}: "
                                 "its rollouts would be in the dataset twice")  # fmt: skip
            seeds[s["seed"]] = str(d)
    tmp = out.with_name(f".{out.name}.merging-{os.getpid()}")
    tmp.mkdir()
    try:
        chunks, position = [], 0
        for d, m in zip(dirs, manifests, strict=True):
            for entry in sorted(m["chunks"], key=lambda c: c["first_rollout"]):
                src = d / entry["file"]
                verify_chunk(src, entry, m.get("keys"))  # never link a damaged chunk
                digest = entry.get(DIGEST) or file_digest(src)
                index = len(chunks)
                link = _link(src, tmp / chunk_name(index))
                source = entry.get("source") or {"dataset": str(d.resolve()), "file": entry["file"],
                                                 "seed": m.get("seed")}  # fmt: skip
                chunks.append(
                    {
                        "index": index,
                        "file": chunk_name(index),
                        "rollouts": entry["rollouts"],
                        "first_rollout": position,
                        "valid": entry["valid"],
                        "bytes": src.stat().st_size,
                        DIGEST: digest,
                        "crc32": entry.get("crc32") or _member_crcs(src),
                        "source": source,
                        "link": link,
                    }
                )
                position += entry["rollouts"]
        n_valid = sum(c["valid"] for c in chunks)
        sources = [s for d, m in zip(dirs, manifests, strict=True) for s in _sources(d, m)]
        manifest = {
            **{k: v for k, v in manifests[0].items() if k not in ("chunks", "counts", "device")},
            "seed": None,
            "rollouts": position,
            "sources": sources,
            "merged": {
                "tool": "jaxslip merge",
                "inputs": [str(d.resolve()) for d in dirs],
                "versions": versions(),
            },
            "complete": True,
            "counts": {"rollouts": position, "valid": n_valid, "invalid": position - n_valid},
            "chunks": chunks,
        }
        write_json(tmp / MANIFEST, manifest)
        os.rename(tmp, out)
    except BaseException:
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()
        raise
    return manifest
