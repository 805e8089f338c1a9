"""Reading an NPZ robot log: the named arrays of ``numpy.savez`` (SPEC §10/§11 names)."""

import os
import zipfile
import zlib

import numpy as np

from jaxslip.errors import InputError
from jaxslip.logs.normalize import normalize_log
from jaxslip.logs.validate import _fail


def read_npz(path: str | os.PathLike, robot=None, contact_f_min: float | None = None,
             notes: list | None = None) -> dict:  # fmt: skip
    """Reads a SPEC §10 ``.npz`` robot log (see ``jaxslip.logs``)."""
    source = os.fspath(path)
    try:
        with open(source, "rb") as f:
            magic = f.read(6)
    except OSError as err:
        _fail(source, None, f"cannot read NPZ log: {err.strerror or err}")
    if magic.startswith(b"\x93NUMPY"):
        _fail(source, None, "a single .npy array, not an NPZ log of named arrays: write the "
              "log with numpy.savez(path, t=..., q=..., ...)")  # fmt: skip
    if not magic.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        _fail(
            source,
            None,
            "not an NPZ file (a zip of named .npy arrays, as numpy.savez "
            "writes): " + ("it is empty" if not magic else f"it starts with {magic!r}"),
        )
    try:
        with np.load(source, allow_pickle=False) as data:
            raw = {}
            for key in data.files:
                try:
                    raw[key] = data[key]
                except ValueError as err:
                    _fail(source, key, f"unreadable array ({err})")
    except InputError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error,
            NotImplementedError) as err:  # fmt: skip
        _fail(source, None, f"cannot read NPZ log: {err}")
    except MemoryError:
        _fail(source, None, "cannot read NPZ log: an array's header asks for more memory "
              "than there is (a corrupt file?)")  # fmt: skip
    return normalize_log(raw, source, robot, contact_f_min, notes)
