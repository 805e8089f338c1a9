"""A dataset's manifest: reading and checking it, its identity, its provenance.

A dataset can also live in memory (``MemoryDataset``: a manifest and the
arrays ``load_rollouts`` would return); ``load_manifest``, ``iter_chunks``-free
``load_rollouts`` and ``describe`` take one wherever they take a directory.
"""

import json
import os
import pathlib
import platform
from typing import NamedTuple

import numpy as np

from jaxslip.errors import InputError
from jaxslip.files import _json_default

MANIFEST = "manifest.json"
FORMAT_VERSION = 1
#: The manifest fields that identify a dataset (``_identity``): a directory holding another
#: dataset is refused (``DatasetWriter``), a resumable stage resumes only on the same one.
IDENTITY_KEYS = (
    "format_version",
    "scenario",
    "seed",
    "rollouts",
    "seconds",
    "config",
    "labels",
)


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


def _identity(header: dict) -> dict:
    """The fields of a manifest that identify its dataset (``IDENTITY_KEYS``).

    A manifest written before the physics implementation was recorded
    (``config.physics.implementation``, issue 24) is MJX's.
    """
    ident = {k: header.get(k) for k in IDENTITY_KEYS}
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
