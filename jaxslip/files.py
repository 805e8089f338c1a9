"""Files written safely: atomic writes, JSON without NaN, output-path checks.

Every output of jaxslip (dataset chunks and manifests, configs, reports, flags)
is written through ``atomic_write_bytes``: a temporary file beside the target,
then ``os.replace``, so a reader never sees half a file and an interrupted
run leaves only whole files. Imports only numpy (the runtime uses it on a
robot's computer). Named ``files`` rather than ``io`` so that it never
shadows the standard library's ``io``.
"""

import json
import os
import pathlib
import re
import tempfile

import numpy as np

from jaxslip.errors import InputError


def _read_umask() -> int:
    """The process's umask, without changing it where the OS tells it (Linux)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                m = re.match(r"Umask:\s*([0-7]+)", line)
                if m:
                    return int(m.group(1), 8)
    except OSError:
        pass
    old = os.umask(0o022)  # elsewhere: read it by setting it, once, at import
    os.umask(old)
    return old


_UMASK = _read_umask()


def atomic_write_bytes(path: str | os.PathLike, write) -> None:
    """Calls ``write(file)`` on a temporary file beside ``path``, then renames it.

    The file gets the mode a plain ``open(path, "w")`` would give it (0666
    less the umask, 0644 by default), not ``mkstemp``'s private 0600.
    """
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~_UMASK)
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def writable_file(path: str | os.PathLike, option: str) -> str:
    """Checks that an output file can be created at ``path``; returns it.

    Args:
      path: the output file.
      option: the command-line option that named it (for the message).

    Raises:
      InputError: its folder does not exist, or ``path`` is a folder.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise InputError(option, None, f"folder {folder} does not exist")
    if os.path.isdir(path):
        raise InputError(option, None, f"{path} is a folder")
    return path


def _input_places(inputs) -> list[tuple[str, str]]:
    """(as given, real path) of each existing input, and of what its folder links to.

    A dataset folder made by ``jaxslip merge`` holds links to other datasets'
    chunk files: the folders they resolve to are inputs too.
    """
    places = []
    for src in inputs:
        if src is None or not os.path.exists(src):
            continue
        real = os.path.realpath(os.fspath(src))
        places.append((os.fspath(src), real))
        if os.path.isdir(real):
            with os.scandir(real) as entries:
                linked = {os.path.dirname(os.path.realpath(e.path)) for e in entries}
            places += [(os.fspath(src), d) for d in sorted(linked - {real})]
    return places


def _inside(path: str, folder: str) -> bool:
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def check_outputs(outputs, inputs) -> None:
    """The output rule: no output is, or lies inside, an input (never overwrite an input).

    Checked before any work starts, through symbolic links (real paths) and
    hard links (an existing output file that is the same file as an input);
    two outputs may not be one path either.

    Args:
      outputs: ``(option, path)`` of each output file or folder (path None: not
        asked for).
      inputs: the input files and folders (paths; None and missing ones are ignored).

    Raises:
      InputError: naming the option, the output and the input it would replace.
    """
    places = _input_places(inputs)
    seen = {}
    for option, path in outputs:
        if path is None:
            continue
        real = os.path.realpath(os.fspath(path))
        if real in seen and seen[real] != option:
            raise InputError(option, None, f"{path} is also the output of {seen[real]}; "
                             "give each output its own path")  # fmt: skip
        seen[real] = option
        for src, place in places:
            if real == place:
                why = f"is the input {src}"
            elif _inside(real, place):
                why = f"lies inside the input {src}"
            elif os.path.isfile(path) and os.path.isfile(place) and os.path.samefile(path, place):
                why = f"is a hard link to the input {src}"
            else:
                continue
            raise InputError(option, None, f"{path} {why} of this command; an output may not "
                             "replace or lie inside an input: choose another path")  # fmt: skip


def not_an_input(path: str | os.PathLike, option: str, inputs) -> str:
    """``check_outputs`` for one output file; returns it.

    Raises:
      InputError: ``path`` is, or lies inside, one of ``inputs`` (or is a hard link to one).
    """
    check_outputs([(option, path)], inputs)
    return os.fspath(path)


def write_json(path: pathlib.Path, obj: dict) -> None:
    """Writes ``obj`` as indented, standard JSON, atomically.

    Numpy scalars and arrays become numbers and lists. NaN and infinities
    are refused (standard JSON has none; Python's ``json`` would write
    ``NaN``, which other readers reject): callers write None where a value
    is undefined.

    Raises:
      ValueError: ``obj`` holds a NaN or an infinity; the message names where.
    """
    try:
        text = json.dumps(obj, indent=2, sort_keys=False, default=_json_default, allow_nan=False)
    except ValueError:
        where = _non_finite(obj, "")
        if where is None:
            raise
        raise ValueError(
            f"{path}: {where[0] or 'the value'} is {where[1]}, which JSON cannot hold; "
            "write None for an undefined value"
        ) from None
    atomic_write_bytes(path, lambda f: f.write((text + "\n").encode()))


def _non_finite(obj, where: str) -> tuple[str, float] | None:
    """(location, value) of the first NaN or infinity in a JSON-like object, or None."""
    if isinstance(obj, dict):
        items = ((f"{where}.{k}" if where else str(k), v) for k, v in obj.items())
    elif isinstance(obj, list | tuple):
        items = ((f"{where}[{i}]", v) for i, v in enumerate(obj))
    elif isinstance(obj, np.ndarray):
        items = ((f"{where}[{i}]", v) for i, v in enumerate(obj.tolist()))
    elif isinstance(obj, float | np.floating) and not np.isfinite(obj):
        return where, float(obj)
    else:
        return None
    for key, value in items:
        found = _non_finite(value, key)
        if found is not None:
            return found
    return None


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


__all__ = ["atomic_write_bytes", "check_outputs", "not_an_input", "writable_file", "write_json"]
