"""One chunk file of a dataset: its name, its reproducible bytes and its checks.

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
"""

import hashlib
import os
import pathlib
import zipfile
import zlib

import numpy as np

from jaxslip.data.keys import ALWAYS_LOADED, widen
from jaxslip.errors import InputError

#: How ``DatasetWriter(compress=True)`` stores chunks (the manifest's ``compression``).
#: Sensor noise leaves float32 series little to take: 22 % smaller at 21 MB/s per core
#: (BENCHMARKS.md, "The data path (issue 31)").
COMPRESSION = "deflate"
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
