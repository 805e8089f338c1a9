"""Writing a dataset: chunk by chunk, atomically, resumable, by one process or several.

Chunks and the manifest are written atomically (temporary file in the same
directory, then ``os.replace``), with the usual file mode (0666 less the
umask, 0644 by default), so an interrupted run leaves only whole chunks, and a
rerun with the same arguments resumes at the first missing one; every chunk of
a dataset holds the same keys.

Several processes (``jaxslip.sharding``: one job over several hosts) write
one dataset folder on shared storage together: each process writes only the
chunks it owns (``sharding.owned``: chunk c is process c mod P's), never the
manifest; process 0 writes the manifest, once the files of all chunks exist
(``DatasetWriter(shared=True)``, ``finish``), and the others wait for it. Such
a dataset is the one a single process writes, chunk for chunk.
"""

import json
import os
import pathlib
import time
from collections.abc import Callable

import numpy as np

from jaxslip.data.chunks import (
    DIGEST,
    _member_crcs,
    _save_chunk,
    check_chunk_file,
    chunk_name,
    file_digest,
    read_chunk,
    verify_chunk,
)
from jaxslip.data.manifest import FORMAT_VERSION, MANIFEST, _identity, _read_manifest
from jaxslip.errors import InputError
from jaxslip.files import _json_default, atomic_write_bytes, write_json

WAIT_S = 1800.0  # several processes: longest wait for another process's next chunk [s]


class DatasetWriter:
    """Writes a dataset chunk by chunk; resumes an interrupted run.

    Args:
      out_dir: dataset directory (created if needed).
      header: manifest fields that identify the run (scenario, seed, config,
        labels, ...). A directory holding a manifest with a different header
        is refused rather than mixed.
      shared: several processes write this folder at once (``sharding.owned``
        says which chunks each writes). Then chunks are written without
        touching the manifest, a chunk counts as done when its file exists
        (files appear whole, atomically), and only the lead (``lead``) writes
        the manifest: when it starts (if none exists) and in ``finish``, after
        waiting for every chunk's file. The others ``wait_complete``.
      lead: with ``shared``, whether this process writes the manifest.
      compress: store the chunks deflate-compressed (``_save_chunk``).
    """

    def __init__(
        self,
        out_dir: str | os.PathLike,
        header: dict,
        shared: bool = False,
        lead: bool = True,
        compress: bool = False,
    ):
        self.dir = pathlib.Path(out_dir)
        self.compress = bool(compress)
        self.header = {"format_version": FORMAT_VERSION, **header}
        self.shared = bool(shared)
        self.lead = bool(lead) or not self.shared
        self.dir.mkdir(parents=True, exist_ok=True)
        path = self.dir / MANIFEST
        if path.exists():
            old = _read_manifest(self.dir)
            if json.loads(json.dumps(_identity(old), default=_json_default)) != json.loads(
                json.dumps(_identity(self.header), default=_json_default)
            ):
                raise InputError(
                    str(path),
                    None,
                    "holds a different dataset (scenario, seed, rollouts, seconds or config "
                    "differ); choose another --out directory or delete it",
                )
            self.chunks = old.get("chunks", [])
            self.keys = old.get("keys") if self.chunks else None
        else:
            self.chunks = []
            self.keys = None
        # chunks a resume found damaged (``has_chunk``), to be written again
        self.regenerated: list[dict] = []
        if self.lead:
            self._write_manifest(complete=False)

    def has_chunk(self, index: int) -> bool:
        """Whether chunk ``index`` was already written, whole (by this or an earlier run).

        Listed in the manifest (shared: its file exists, any process's, this
        run's or an earlier one's) and intact (``verify_chunk``: size and
        checksum where the manifest records them, else every member's CRC-32).
        A damaged chunk is not kept: it is added to ``regenerated`` (index,
        file and what is wrong) and counts as missing, so a resume writes it
        again. An intact chunk of an older manifest gets its size and checksum
        recorded (in the manifest the run writes next).
        """
        path = self.dir / chunk_name(index)
        entry = next((c for c in self.chunks if c["index"] == index), None)
        if not path.exists() or (entry is None and not self.shared):
            return False
        try:
            verify_chunk(path, entry, self.keys)
        except InputError as err:
            self.regenerated = [r for r in self.regenerated if r["index"] != index]
            self.regenerated.append({"index": index, "file": chunk_name(index),
                                     "problem": err.problem})  # fmt: skip
            return False
        if entry is not None and entry.get(DIGEST) is None:  # an older manifest's: record them
            entry.update({"bytes": path.stat().st_size, DIGEST: file_digest(path),
                          "crc32": _member_crcs(path)})  # fmt: skip
        return True

    def write_chunk(self, index: int, arrays: dict) -> None:
        """Writes one chunk of rollouts atomically and records it in the manifest.

        The entry records the file's size (``bytes``), checksum (``DIGEST``)
        and its arrays' CRC-32s (``crc32``), which readers check.

        Raises:
          InputError: the chunk's keys differ from those of the chunks already
            in the dataset (a dataset never mixes layouts).
        """
        keys = sorted(arrays)
        if self.keys is not None and keys != self.keys:
            raise InputError(
                str(self.dir / MANIFEST),
                "keys",
                f"the dataset holds {self.keys}; refusing a chunk with {keys}",
            )
        self.keys = keys
        n = int(arrays["valid"].shape[0])
        path = self.dir / chunk_name(index)
        atomic_write_bytes(path, lambda f: _save_chunk(f, arrays, self.compress))
        entry = {
            "index": index,
            "file": chunk_name(index),
            "rollouts": n,
            "first_rollout": int(arrays["rollout_index"][0]),
            "valid": int(np.sum(arrays["valid"])),
            "bytes": path.stat().st_size,
            DIGEST: file_digest(path),  # of the file on disk (from the page cache)
            "crc32": _member_crcs(path),
        }
        self.chunks = [c for c in self.chunks if c["index"] != index] + [entry]
        self.chunks.sort(key=lambda c: c["index"])
        if not self.shared:
            self._write_manifest(complete=False)

    def finish(
        self, extra: dict | None = None, n_chunks: int | None = None, wait_s: float = WAIT_S
    ) -> dict:
        """Marks the dataset complete; returns the final manifest.

        Shared (the lead only): first waits until the files of chunks
        ``0 .. n_chunks - 1`` exist and are intact, then lists them from the
        files themselves (a damaged chunk's owner writes it again on resume:
        it counts as missing until then; where the manifest of an earlier run
        records a checksum, the file must match it).

        Raises:
          InputError: shared, and no further chunk file appeared (or a damaged
            one was not replaced) for ``wait_s`` seconds (naming the first
            missing chunk), or chunks with other keys.
        """
        if self.shared:
            if n_chunks is None:
                raise ValueError("a shared DatasetWriter needs n_chunks to finish")
            known = {c["index"]: c for c in self.chunks}
            found = wait_for_chunks(
                self.dir, n_chunks, wait_s, check=lambda b: _chunk_entry(self.dir, b, known.get(b))
            )
            self.chunks = [found[b] for b in range(n_chunks)]
            keys = {tuple(c.pop("keys")) for c in self.chunks}
            if len(keys) > 1:
                raise InputError(str(self.dir), "keys", f"chunks hold different arrays: {keys}")
            self.keys = list(keys.pop()) if keys else None
        return self._write_manifest(complete=True, extra=extra)

    def wait_complete(self, n_chunks: int, wait_s: float = WAIT_S) -> dict:
        """Shared, not the lead: waits for the lead's complete manifest; returns it.

        Raises:
          InputError: no further chunk appeared, or the manifest was not marked
            complete, within ``wait_s`` seconds.
        """
        wait_for_chunks(self.dir, n_chunks, wait_s)
        deadline = time.monotonic() + wait_s
        while True:
            manifest = _read_manifest(self.dir) if (self.dir / MANIFEST).exists() else {}
            if manifest.get("complete") and len(manifest.get("chunks", ())) == n_chunks:
                return manifest
            if time.monotonic() > deadline:
                raise InputError(str(self.dir / MANIFEST), "complete", f"every chunk exists, but "
                                 f"process 0 did not write the complete manifest within "
                                 f"{wait_s:g} s")  # fmt: skip
            time.sleep(0.2)

    def _write_manifest(self, complete: bool, extra: dict | None = None) -> dict:
        n_valid = sum(c["valid"] for c in self.chunks)
        n_total = sum(c["rollouts"] for c in self.chunks)
        manifest = {
            **self.header,
            **(extra or {}),
            "complete": complete,
            "counts": {"rollouts": n_total, "valid": n_valid, "invalid": n_total - n_valid},
            "keys": self.keys,
            "chunks": self.chunks,
        }
        write_json(self.dir / MANIFEST, manifest)
        return manifest


def wait_for_chunks(
    directory: str | os.PathLike,
    n_chunks: int,
    wait_s: float = WAIT_S,
    check: Callable[[int], dict] | None = None,
) -> dict[int, dict]:
    """Waits until the files of chunks ``0 .. n_chunks - 1`` exist in ``directory``.

    The clock restarts whenever another chunk appears, so a slow job that
    makes progress never times out; a process that died does.

    Args:
      directory: the dataset folder.
      n_chunks: how many chunks the dataset has.
      wait_s: the longest wait without progress [s].
      check: with it, a chunk's file counts only once ``check(index)``
        returns (its result is kept) rather than raise ``InputError`` (a
        damaged file, which its owner is to write again); a file that failed
        is checked again when it changes (size, time or inode).

    Returns:
      ``{index: check(index)}`` (with ``check``; else an empty dict).

    Raises:
      InputError: no new chunk for ``wait_s`` seconds (naming the first
        missing one, or what is wrong with the first damaged one).
    """
    directory = pathlib.Path(directory)
    found: dict[int, dict] = {}
    failed: dict[int, tuple] = {}  # index -> (file signature, problem) of a damaged chunk

    def ready(b: int) -> bool:
        path = directory / chunk_name(b)
        try:
            st = path.stat()
        except OSError:
            return False
        if check is None:
            return True
        sig = (st.st_ino, st.st_size, st.st_mtime_ns)
        if b in failed and failed[b][0] == sig:
            return False
        try:
            found[b] = check(b)
        except InputError as err:
            failed[b] = (sig, err.problem)
            return False
        failed.pop(b, None)
        return True

    missing = [b for b in range(n_chunks) if not ready(b)]
    last = time.monotonic()
    pause = 0.05
    while missing:
        time.sleep(pause)
        pause = min(2 * pause, 1.0)
        still = [b for b in missing if not ready(b)]
        if len(still) < len(missing):
            last = time.monotonic()
        elif time.monotonic() - last > wait_s:
            damaged = failed.get(still[0])
            problem = (
                f"{len(still)} of {n_chunks} chunks still missing after {wait_s:g} s without "
                "progress; did a process of the job stop? Rerun the same command on every "
                "process to resume"
            )
            if damaged is not None:
                problem = f"still damaged after {wait_s:g} s ({damaged[1]})"
            raise InputError(str(directory / chunk_name(still[0])), None, problem)
        missing = still
    return found


def _chunk_entry(directory: pathlib.Path, index: int, known: dict | None = None) -> dict:
    """A manifest's entry for a chunk, read from its file (with its ``keys``, for a check).

    Args:
      directory: the dataset folder.
      index: the chunk.
      known: its entry in an earlier manifest, if any: a recorded size and
        checksum must match (the same arrays give the same bytes).

    Raises:
      InputError: the chunk is damaged or unreadable.
    """
    path = directory / chunk_name(index)
    known = {k: known[k] for k in ("bytes", DIGEST, "crc32") if k in known} if known else None
    check_chunk_file(path, known, checksum=False)
    try:
        digest = file_digest(path)
    except OSError as err:
        raise InputError(str(path), None, f"unreadable chunk ({err})") from None
    if known and known.get(DIGEST, digest) != digest:
        check_chunk_file(path, known, checksum=True)  # names what is wrong
    arrays = read_chunk(path, known, ["valid", "rollout_index"], checksum=False)
    crcs = _member_crcs(path)
    valid, first = arrays["valid"], arrays["rollout_index"]
    return {"index": index, "file": chunk_name(index), "rollouts": int(valid.shape[0]),
            "first_rollout": int(first[0]), "valid": int(np.sum(valid)),
            "bytes": path.stat().st_size, DIGEST: digest, "crc32": crcs,
            "keys": sorted(crcs)}  # fmt: skip
