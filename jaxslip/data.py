"""The one dataset format: simulated rollouts on disk (SPEC §10).

A dataset is a directory::

    DIR/manifest.json        scenario, seed, config, label parameters, versions,
                             device, chunk list, counts of valid/invalid rollouts
    DIR/chunk_00000.npz      rollouts [0, n0): arrays with a leading rollout axis
    DIR/chunk_00001.npz      rollouts [n0, n1) ...

Every array in a chunk has a leading rollout axis (N, T, ...) except ``t``
(T,), common to all rollouts. Keys are the robot-log names of SPEC §10
(``foot_pos_b``, ``foot_vel_b``, ``foot_pos_des_b``, ``foot_vel_des_b``, ``q``,
``qd``, ``q_des``, ``qd_des``, ``tau``, ``gravity_b``), the IMU readings
(``imu_gyro_b``, ``imu_acc_b``), the ground truth (``contact_true``,
``contact_force_n``, ``foot_vel_w``, ``slip_label``, ``stance_planned``,
``foot_mu``, ``base_pos_w``, ``base_quat_w``, ``base_vel_w``), and per rollout
``valid`` (N,), ``rollout_index`` (N,) and ``gait`` (N,) ``'<U5'`` ("crawl"
or "trot"). Which time series a dataset holds is chosen when it is simulated
(``jaxslip.generate.RECORD_DEFAULT``, or all of them); the manifest lists the
keys of its chunks under ``keys``. Datasets written before ``gait`` and
``keys`` existed (all 21 series) load as they are.

Chunks and the manifest are written atomically (temporary file in the same
directory, then ``os.replace``), with the usual file mode (0666 less the
umask, 0644 by default), so an interrupted run leaves only whole chunks, and a
rerun with the same arguments resumes at the first missing one; every chunk of
a dataset holds the same keys.

Each chunk's manifest entry records the file's size (``bytes``), its
checksum (``sha256``, ``DIGEST``) and the CRC-32 of each of its arrays
(``crc32``, as the zip directory holds them); a chunk's bytes depend only on
its arrays (``_save_chunk``), so a regenerated chunk has the same checksum.
Every reader (``read_chunk``) refuses a damaged chunk with an ``InputError``
naming the file: missing, empty, another size, not a whole zip archive,
other CRC-32s (e.g. another dataset's chunk), an array missing or failing its
CRC-32 as it is read, other rollout counts. The whole-file checksum is
compared on a resume (``DatasetWriter.has_chunk``, which then writes a
damaged chunk again), by ``merge`` and ``verify_chunk``, and on every read
only with ``VERIFY_CHECKSUM``. Manifests written before these fields (format
1 all the same) get the checks their entries allow: the zip structure, the
CRC-32 of each array read, the rollout counts.

Several processes (``jaxslip.sharding``: one job over several hosts) write
one dataset folder on shared storage together: each process writes only the
chunks it owns (``sharding.owned``: chunk c is process c mod P's), never the
manifest; process 0 writes the manifest, once the files of all chunks exist
(``DatasetWriter(shared=True)``, ``finish``), and the others wait for it. Such
a dataset is the one a single process writes, chunk for chunk.

A dataset can also live in memory (``MemoryDataset``: a manifest and the
arrays ``load_rollouts`` would return); ``load_manifest``, ``iter_chunks``-free
``load_rollouts`` and ``describe`` take one wherever they take a directory.
"""

import hashlib
import json
import os
import pathlib
import platform
import time
import zipfile
import zlib
from collections.abc import Callable, Iterator
from typing import NamedTuple

import numpy as np

from jaxslip.errors import InputError
from jaxslip.files import _json_default, atomic_write_bytes, write_json

MANIFEST = "manifest.json"
FORMAT_VERSION = 1
ALWAYS_LOADED = ("t", "valid", "rollout_index")  # loaded whatever keys are asked for
#: Series a dataset need not store, each with the stored series it is read from: the feet
#: in B are the forward kinematics of the measured joints (SPEC §2, ``kinematics.feet_b``,
#: as the simulator computes them), read with the dataset's robot.
DERIVED = {"foot_pos_b": ("q",), "foot_vel_b": ("q", "qd")}
_DERIVE_ROLLOUTS = 128  # rollouts whose feet are computed at once (bounded memory)
#: Series a dataset stores as float16 (half the bytes; read back as float32, ``widen``):
#: those whose rounding to float16 changes no flag, count or metric of the frozen tests,
#: each alone and all together (with the derived feet); the rest stay float32 (q, qd,
#: foot_pos_des_b, base_quat_w change flags in float16, foot_vel_des_b a calibrated sweep's
#: counts; bfloat16 changes flags for 8 of the 13 series, tau's among them).
#: BENCHMARKS.md, "The data path (issue 31)".
STORED_HALF = ("tau", "gravity_b", "imu_gyro_b", "imu_acc_b", "base_vel_w", "foot_mu")


def widen(arrays: dict) -> dict:
    """``arrays`` with every float16 one as float32 (numpy or JAX: where it is)."""
    return {k: v.astype(np.float32) if v.dtype == np.float16 else v for k, v in arrays.items()}


#: How ``DatasetWriter(compress=True)`` stores chunks (the manifest's ``compression``).
#: Sensor noise leaves float32 series little to take: 22 % smaller at 21 MB/s per core
#: (BENCHMARKS.md, "The data path (issue 31)").
COMPRESSION = "deflate"
WAIT_S = 1800.0  # several processes: longest wait for another process's next chunk [s]
DIGEST = "sha256"  # the hashlib algorithm of a chunk entry's checksum (the entry's key)
# Whether readers also hash every chunk whole (DIGEST). They always check its size, the
# CRC-32 of each member (the zip directory, against the manifest's) and each array they read
# (against its CRC-32), which costs next to nothing; the whole-file hash reads everything
# again: 64 rollouts x 10 s (262 MiB, page cache, 2 cores), 4 arrays 0.13 s -> 0.34 s, all
# 0.51 s -> 0.77 s (sha256 at about 1 GiB/s).
# Resumes (``DatasetWriter.has_chunk``), ``merge`` and ``verify_chunk`` hash every chunk.
VERIFY_CHECKSUM = False
REGENERATE = (
    "rerun the jaxslip simulate command that wrote the dataset (same arguments) to regenerate it"
)
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # chunk members' timestamp: the same arrays, the same bytes
# what a damaged chunk can raise while numpy and zipfile read it
_READ_ERRORS = (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error,
                NotImplementedError)  # fmt: skip


def chunk_name(index: int) -> str:
    """File name of chunk ``index``."""
    return f"chunk_{index:05d}.npz"


def file_digest(path: str | os.PathLike) -> str:
    """The hex checksum (``DIGEST``) of a file's bytes, read in blocks."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, DIGEST).hexdigest()


def _member_crcs(path: pathlib.Path) -> dict[str, str]:
    """``{array: CRC-32 (8 hex digits)}`` of a chunk, from its zip directory (no data read)."""
    with zipfile.ZipFile(path) as zf:
        return {i.filename.removesuffix(".npy"): f"{i.CRC:08x}" for i in zf.infolist()}


def _save_chunk(f, arrays: dict, compress: bool = False) -> None:
    """Writes ``arrays`` to the open file ``f`` as an ``.npz``, reproducibly.

    ``np.savez`` stamps each member with the time of writing; here every
    member has the same fixed timestamp and the members come in key order,
    so the same arrays give the same bytes (and checksum) whenever and
    wherever they are written: a regenerated chunk is the original, bit for bit.
    ``compress``: members deflated (``COMPRESSION``, as ``np.savez_compressed``
    stores them; ``np.load`` reads either), at zlib's fastest level.
    """
    mode = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(f, mode="w", compression=mode, compresslevel=1 if compress else None,
                         allowZip64=True) as zf:  # fmt: skip
        for key in sorted(arrays):
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_TIME)
            info.compress_type = mode
            info._compresslevel = 1  # zlib level (Python ≥ 3.13 also names it compress_level)
            with zf.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(arrays[key]), allow_pickle=False)


def _fix(entry: dict | None) -> str:
    """What to do about a damaged chunk: regenerate it where it was simulated."""
    source = (entry or {}).get("source")
    if isinstance(source, dict) and source.get("dataset"):  # a merged dataset's link
        return (f"regenerate it in {source['dataset']} (rerun the jaxslip simulate command that "
                "wrote it), then merge again")  # fmt: skip
    return REGENERATE


def check_chunk_file(
    path: str | os.PathLike, entry: dict | None = None, checksum: bool | None = None
) -> None:
    """Checks a chunk file against its manifest entry, before it is read.

    Checks that the file exists and is not empty, its size (the entry's
    ``bytes``), its checksum (the entry's ``DIGEST`` key, with ``checksum``),
    that it ends as a zip archive does (a truncated file does not) and that
    its members' CRC-32s are those the entry records (``crc32``: another
    dataset's chunk of the same size has other ones). Entries written before
    these were recorded have none of them: then the zip structure is all
    that is checked here (``read_chunk`` checks each array it reads against
    the archive's CRC-32).

    Args:
      path: the chunk file.
      entry: its manifest entry (None: none known).
      checksum: whether to compare the checksum (reads the whole file;
        None: ``VERIFY_CHECKSUM``).

    Raises:
      InputError: naming the file and what is wrong with it.
    """
    path = pathlib.Path(path)
    fix = _fix(entry)
    entry = entry or {}
    checksum = VERIFY_CHECKSUM if checksum is None else checksum
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise InputError(
            str(path), None, f"chunk file missing (the manifest lists it); {fix}"
        ) from None
    except OSError as err:
        raise InputError(str(path), None, f"unreadable chunk ({err}); {fix}") from None
    if size == 0:
        raise InputError(str(path), None, f"empty chunk file (0 bytes); {fix}")
    if entry.get("bytes") is not None and size != entry["bytes"]:
        raise InputError(str(path), None, f"chunk is {size} bytes, the manifest records "
                         f"{entry['bytes']} (truncated or overwritten); {fix}")  # fmt: skip
    if checksum and entry.get(DIGEST) is not None:
        try:
            digest = file_digest(path)
        except OSError as err:
            raise InputError(str(path), None, f"unreadable chunk ({err}); {fix}") from None
        if digest != entry[DIGEST]:
            raise InputError(str(path), None, f"{DIGEST} checksum differs from the manifest's "
                             f"(a damaged chunk, or another dataset's); {fix}")  # fmt: skip
    if not zipfile.is_zipfile(path):
        raise InputError(str(path), None, f"not a whole .npz (zip) archive (truncated, or "
                         f"not a chunk); {fix}")  # fmt: skip
    if isinstance(entry.get("crc32"), dict):
        try:
            crcs = _member_crcs(path)
        except _READ_ERRORS as err:
            raise InputError(str(path), None, f"unreadable chunk ({type(err).__name__}: {err}); "
                             f"{fix}") from None  # fmt: skip
        for key, crc in entry["crc32"].items():
            if key not in crcs:
                raise InputError(str(path), key, f"array missing from the chunk (the manifest "
                                 f"lists it); {fix}")  # fmt: skip
            if crcs[key] != crc:
                raise InputError(str(path), key, f"CRC-32 {crcs[key]} differs from the "
                                 f"manifest's {crc} (a damaged chunk, or another dataset's); "
                                 f"{fix}")  # fmt: skip


def read_chunk(
    path: str | os.PathLike,
    entry: dict | None = None,
    keys: list[str] | None = None,
    listed: list[str] | None = None,
    checksum: bool | None = None,
) -> dict[str, np.ndarray]:
    """Reads a chunk's arrays; refuses a damaged chunk rather than return wrong data.

    ``check_chunk_file`` first; then every array read is checked against the
    archive's CRC-32, the chunk must hold every array the manifest lists and
    as many rollouts as its entry records.

    Args:
      path: the chunk file.
      entry: its manifest entry (None: none known).
      keys: arrays to read (default: all). ``t``, ``valid`` and
        ``rollout_index`` are always included.
      listed: the arrays the manifest lists for every chunk (its ``keys``;
        None: not recorded).
      checksum: whether to compare the checksum with the entry's (None:
        ``VERIFY_CHECKSUM``).

    Raises:
      InputError: a damaged chunk (naming the file, and the array where one is
        at fault), or a key the dataset lacks.
    """
    path = pathlib.Path(path)
    check_chunk_file(path, entry, checksum)
    fix = _fix(entry)
    try:
        with np.load(path, allow_pickle=False) as npz:
            present = set(npz.files)
            lacking = [k for k in (listed or ()) if k not in present]
            if lacking:
                raise InputError(str(path), lacking[0], f"array missing from the chunk (the "
                                 f"manifest lists it); {fix}")  # fmt: skip
            names = npz.files if keys is None else sorted(set(keys) | set(ALWAYS_LOADED))
            missing = [k for k in names if k not in present]
            if missing:
                raise InputError(str(path), missing[0], "no such array in the dataset")
            out = {}
            for k in names:
                try:
                    out[k] = npz[k]
                except _READ_ERRORS as err:
                    raise InputError(str(path), k, f"unreadable array "
                                     f"({type(err).__name__}: {err}); {fix}") from None  # fmt: skip
    except InputError:
        raise
    except _READ_ERRORS as err:
        raise InputError(str(path), None, f"unreadable chunk ({type(err).__name__}: {err}); "
                         f"{fix}") from None  # fmt: skip
    out = widen(out)
    n = (entry or {}).get("rollouts")
    if n is not None and "valid" in out and out["valid"].shape[:1] != (n,):
        raise InputError(str(path), "valid", f"holds {len(out['valid'])} rollouts, the "
                         f"manifest records {n}; {fix}")  # fmt: skip
    return out


def verify_chunk(
    path: str | os.PathLike, entry: dict | None = None, listed: list[str] | None = None
) -> None:
    """Checks a whole chunk file, as a resume does before it keeps a chunk.

    With the entry's checksum: size and checksum (``check_chunk_file``).
    Without (older manifests): every member's CRC-32, the arrays the manifest
    lists and the number of rollouts, streamed without loading the arrays.

    Args:
      path: the chunk file.
      entry: its manifest entry (None: none known).
      listed: the arrays the manifest lists for every chunk (None: not recorded).

    Raises:
      InputError: the chunk is damaged (naming the file and what is wrong).
    """
    path = pathlib.Path(path)
    check_chunk_file(path, entry, checksum=True)
    if (entry or {}).get(DIGEST) is not None:
        return  # the bytes written, exactly
    fix = _fix(entry)
    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
            if bad is not None:
                raise InputError(str(path), bad.removesuffix(".npy"), f"CRC-32 check failed; {fix}")
            present = {n.removesuffix(".npy") for n in zf.namelist()}
    except InputError:
        raise
    except _READ_ERRORS as err:
        raise InputError(str(path), None, f"unreadable chunk ({type(err).__name__}: {err}); "
                         f"{fix}") from None  # fmt: skip
    lacking = [k for k in (listed or ()) if k not in present]
    if lacking:
        raise InputError(str(path), lacking[0], f"array missing from the chunk (the manifest "
                         f"lists it); {fix}")  # fmt: skip
    read_chunk(path, entry, ["valid"], checksum=False)  # the rollouts it holds


def versions() -> dict:
    """Versions of the packages that determine the results."""
    import jax
    import mujoco

    import jaxslip

    out = {
        "jaxslip": jaxslip.__version__,
        "jax": jax.__version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }
    try:
        from importlib.metadata import version

        out["mujoco-mjx"] = version("mujoco-mjx")
        out["optax"] = version("optax")
    except Exception:  # noqa: BLE001 - metadata is informative only
        pass
    return out


def device_info(mesh=None) -> dict:
    """The JAX backend, its devices, and how many of them a computation used.

    Args:
      mesh: the ``jaxslip.sharding`` mesh the work ran on; its record
        (``devices_used``, device ids and kinds, process index and count) is
        added. None: ``devices_used`` is 1 (one device, unsharded).

    Returns:
      dict with ``backend``, ``devices`` (kinds of all devices), ``count``,
      ``host``, ``devices_used`` and, with a mesh, ``sharding.describe``'s fields.
    """
    import jax

    devices = jax.devices()
    out = {
        "backend": jax.default_backend(),
        "devices": [d.device_kind for d in devices],
        "count": len(devices),
        "host": platform.node(),
        "devices_used": 1,
    }
    if mesh is not None:
        from jaxslip import sharding

        out.update(sharding.describe(mesh))
    return out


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

    IDENTITY_KEYS = (
        "format_version",
        "scenario",
        "seed",
        "rollouts",
        "seconds",
        "config",
        "labels",
    )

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


def _identity(header: dict) -> dict:
    """The fields of a manifest that identify its dataset (``DatasetWriter.IDENTITY_KEYS``).

    A manifest written before the physics implementation was recorded
    (``config.physics.implementation``, issue 24) is MJX's.
    """
    ident = {k: header.get(k) for k in DatasetWriter.IDENTITY_KEYS}
    solver = (ident.get("config") or {}).get("physics")
    if isinstance(solver, dict) and "implementation" not in solver:
        config = {**ident["config"], "physics": {"implementation": "mjx", **solver}}
        ident["config"] = config
    return ident


def _read_manifest(directory: pathlib.Path) -> dict:
    path = pathlib.Path(directory) / MANIFEST
    if not path.exists():
        raise InputError(str(directory), None, f"no {MANIFEST}: not a jaxslip dataset")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise InputError(str(path), None, f"unreadable manifest ({err})") from None
    if not isinstance(manifest, dict) or manifest.get("format_version") != FORMAT_VERSION:
        raise InputError(
            str(path),
            "format_version",
            f"expected {FORMAT_VERSION}, got {manifest.get('format_version')!r}",
        )
    if not isinstance(manifest.get("chunks"), list):
        raise InputError(str(path), "chunks", "missing or not a list")
    return manifest


class MemoryDataset(NamedTuple):
    """A dataset held in memory, as a directory of it loads.

    ``jaxslip.generate.simulate_scenario`` returns one; ``load_manifest``,
    ``load_rollouts`` and ``describe`` take it in place of a directory, so a
    tuner reads simulated rollouts without a round trip through the disk.

    Attributes:
      manifest: the manifest its directory would hold (``keys``, ``counts``,
        scenario, seed, config, ...).
      arrays: the dict ``load_rollouts`` returns: ``t`` (T,), ``valid``,
        ``rollout_index``, ``gait`` (N,) and (N, T, ...) time series.
      name: how messages name it, in place of a file.
    """

    manifest: dict
    arrays: dict
    name: str = "<simulated in memory>"

    def __str__(self) -> str:
        return self.name

    def __repr__(self) -> str:
        return f"MemoryDataset({self.name!r}, keys={sorted(self.arrays)})"


Source = str | os.PathLike | MemoryDataset


def source_identity(directory: Source):
    """A dataset as a resumable stage (a sweep) records it.

    Its folder's real path, or, in memory, the fields of its manifest that identify it
    (scenario, seed, rollouts, config, ...): a rerun that simulates the same rollouts resumes.
    """
    if not isinstance(directory, str | os.PathLike):  # in memory, or simulated on the device
        return {"simulated": json.loads(json.dumps(_identity(directory.manifest),
                                                   default=_json_default))}  # fmt: skip
    return str(pathlib.Path(directory).resolve())


def manifest_location(directory: Source) -> str:
    """Where a dataset's manifest is: the resolved ``DIR/manifest.json``, or the in-memory name."""
    if not isinstance(directory, str | os.PathLike):  # in memory, or simulated on the device
        return str(directory)
    return str(pathlib.Path(directory, MANIFEST).resolve())


def describe(directory: Source) -> str:
    """How messages name a dataset's arrays: ``DIR/chunk_*.npz`` or the in-memory name."""
    if isinstance(directory, MemoryDataset):
        return directory.name
    return os.path.join(os.fspath(directory), "chunk_*.npz")


def load_manifest(directory: Source) -> dict:
    """Reads and checks ``DIR/manifest.json`` (an in-memory dataset's manifest as it is)."""
    if isinstance(directory, MemoryDataset):
        return directory.manifest
    return _read_manifest(pathlib.Path(directory))


def derivable(stored) -> set[str]:
    """The ``DERIVED`` series that arrays ``stored`` give without storing them."""
    stored = set(stored)
    return {k for k, src in DERIVED.items() if k not in stored and set(src) <= stored}


def robot_of_manifest(manifest: dict, source: str = "dataset"):
    """The robot a dataset was simulated with (its manifest's ``robot``).

    A dataset records the runtime part of its robot (``Robot.to_config``), so
    reading it needs no MuJoCo; datasets written before robots were recorded
    are of ``robots.DEFAULT`` (HyQ, the only robot then).
    """
    from jaxslip import robots

    if "robot" in manifest:
        return robots.from_config(manifest["robot"], source)
    return robots.load(robots.DEFAULT)


def _stored_for(keys: list[str] | None, stored) -> list[str] | None:
    """The stored arrays to read for ``keys``: a derived series' sources in its place."""
    if keys is None:
        return None
    wanted = set(keys)
    for k in derivable(stored) & wanted:
        wanted = (wanted - {k}) | set(DERIVED[k])
    return sorted(wanted)


def with_derived(arrays: dict, keys: list[str] | None, manifest: dict, source: str,
                 stored=None) -> dict:  # fmt: skip
    """``arrays`` read for ``keys`` (None: all), with the ``DERIVED`` series asked for added.

    Sources read only to derive a series are dropped again. Host (numpy) arrays are
    derived in blocks of ``_DERIVE_ROLLOUTS`` rollouts and come back to the host; JAX
    arrays stay on their device (``jaxslip.generate.Simulation``).

    Args:
      arrays: the arrays read (a derived series' sources among them).
      keys: the series asked for (None: all there are).
      manifest: the dataset's manifest (its robot's kinematics).
      source: the dataset's name, for errors.
      stored: the series the dataset stores (default: those of ``arrays``).
    """
    stored = arrays if stored is None else stored
    want = sorted(derivable(stored) if keys is None else derivable(stored) & set(keys))
    if not want:
        return arrays
    from jaxslip.model import kinematics

    feet = kinematics.jitted_feet_b(robot_of_manifest(manifest, source))
    q = arrays["q"]
    qd = arrays["qd"] if "qd" in arrays else q * 0
    if not isinstance(q, np.ndarray):  # on the device: at once, no copy to the host
        pos, vel = feet(q, qd)
    else:
        n, block = q.shape[0], min(_DERIVE_ROLLOUTS, q.shape[0])
        parts = []
        for i in range(0, n, block):  # one compiled shape: the last block padded
            rows = slice(i, min(i + block, n))
            pad = [(0, block - (rows.stop - i))] + [(0, 0)] * (q.ndim - 1)
            p, v = feet(np.pad(q[rows], pad), np.pad(qd[rows], pad))
            parts.append((np.asarray(p)[: rows.stop - i], np.asarray(v)[: rows.stop - i]))
        pos, vel = (np.concatenate([x[j] for x in parts]) for j in (0, 1))
    derived = {"foot_pos_b": pos, "foot_vel_b": vel}
    out = {k: v for k, v in arrays.items() if keys is None or k in keys or k in ALWAYS_LOADED}
    return out | {k: derived[k] for k in want}


def available_keys(directory: Source) -> set[str]:
    """The series a dataset gives: those it stores (its first chunk's) and ``derivable`` ones."""
    if isinstance(directory, MemoryDataset):
        stored = set(directory.arrays)
    else:
        directory = pathlib.Path(directory)
        manifest = _read_manifest(directory)
        stored = set(manifest.get("keys") or ())
        if not stored and manifest["chunks"]:
            first = manifest["chunks"][0]
            stored = set(read_chunk(directory / first["file"], first))
    return stored | derivable(stored)


def iter_chunks(
    directory: str | os.PathLike, keys: list[str] | None = None
) -> Iterator[dict[str, np.ndarray]]:
    """Yields the dataset's chunks in rollout order, one dict of arrays at a time.

    Args:
      directory: dataset directory.
      keys: arrays to load (default: all, the ``DERIVED`` ones it does not store
        included). ``t``, ``valid`` and ``rollout_index`` are always included.

    Raises:
      InputError: not a dataset, a damaged chunk (``read_chunk``: size,
        checksum, zip structure, CRC-32, arrays, rollouts), or a key it lacks.
    """
    directory = pathlib.Path(directory)
    manifest = _read_manifest(directory)
    listed = manifest.get("keys")
    for entry in sorted(manifest["chunks"], key=lambda c: c["first_rollout"]):
        path = directory / entry["file"]
        stored = listed
        if stored is None:  # datasets before ``keys``: what the chunk holds
            with np.load(path, allow_pickle=False) as npz:
                stored = [k for k in npz.files]
        arrays = read_chunk(path, entry, _stored_for(keys, stored), listed)
        yield with_derived(arrays, keys, manifest, str(path), stored)


def load_rollouts(directory: Source, keys: list[str] | None = None) -> dict[str, np.ndarray]:
    """Loads a whole dataset: a dict of numpy arrays with a leading rollout axis.

    ``t`` is (T,); ``valid``, ``rollout_index`` and ``gait`` (where recorded)
    are (N,); every other array is (N, T, ...). Invalid rollouts (fallen,
    diverged) are included and marked by ``valid``: filter with
    ``data[k][data["valid"]]`` before tuning.

    Args:
      directory: dataset directory, or a ``MemoryDataset``.
      keys: arrays to load (default: all). ``t``, ``valid`` and
        ``rollout_index`` are always included.

    Raises:
      InputError: not a dataset, a chunk damaged or unreadable (``read_chunk``),
        or a key it lacks (naming the file or in-memory dataset and the key).
    """
    if isinstance(directory, MemoryDataset):
        arrays = directory.arrays
        sources = _stored_for(keys, arrays)
        names = list(arrays) if sources is None else sorted(set(sources) | set(ALWAYS_LOADED))
        missing = [k for k in names if k not in arrays]
        if missing:
            raise InputError(directory.name, missing[0], "no such array in the dataset")
        return with_derived(widen({k: arrays[k] for k in names}), keys, directory.manifest,
                            directory.name, arrays)  # fmt: skip
    chunks = list(iter_chunks(directory, keys))
    if not chunks:
        raise InputError(str(directory), None, "dataset has no chunks yet")
    out = {"t": chunks[0]["t"]}
    for k in chunks[0]:
        if k != "t":
            out[k] = np.concatenate([c[k] for c in chunks], axis=0)
    return out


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
