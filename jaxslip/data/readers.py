"""Reading a whole dataset back: its chunks in rollout order, or all of it at once.

Each chunk is checked as it is read (``chunks.read_chunk``) and given the
series the dataset derives rather than stores (``keys.with_derived``).
"""

import os
import pathlib
from collections.abc import Iterator

import numpy as np

from jaxslip.data.chunks import read_chunk
from jaxslip.data.keys import ALWAYS_LOADED, _stored_for, derivable, widen, with_derived
from jaxslip.data.manifest import MemoryDataset, Source, _read_manifest
from jaxslip.errors import InputError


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
