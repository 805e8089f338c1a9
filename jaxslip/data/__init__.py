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

The format's parts, one module each (every public name is also ``jaxslip.data.<name>``):

* ``keys``: the series a dataset holds: those always loaded, those derived on
  reading (``DERIVED``), those stored as float16 (``STORED_HALF``, ``widen``);
* ``manifest``: reading and checking the manifest, a dataset's identity and
  provenance (``versions``, ``device_info``), the in-memory dataset
  (``MemoryDataset``) that stands in for a directory;
* ``chunks``: one chunk file: its name, its reproducible bytes, its checks
  (``read_chunk``, ``verify_chunk``);
* ``writer``: ``DatasetWriter``: chunk by chunk, atomically, resumable, by one
  process or several;
* ``readers``: a whole dataset read back (``load_rollouts``, ``iter_chunks``);
* ``merge``: datasets of one scenario and settings merged into one folder.
"""

# ``_save_chunk``, ``_identity``, ``_chunk_entry`` and ``write_json`` (``jaxslip.files``'):
# reached as ``data.<name>`` by tests and experiments written before the package
from jaxslip.data.chunks import (
    COMPRESSION,
    DIGEST,
    REGENERATE,
    VERIFY_CHECKSUM,
    check_chunk_file,
    chunk_name,
    file_digest,
    read_chunk,
    verify_chunk,
)
from jaxslip.data.chunks import _save_chunk as _save_chunk
from jaxslip.data.keys import ALWAYS_LOADED, DERIVED, STORED_HALF, derivable, widen, with_derived
from jaxslip.data.manifest import (
    FORMAT_VERSION,
    IDENTITY_KEYS,
    MANIFEST,
    MemoryDataset,
    Source,
    describe,
    device_info,
    load_manifest,
    manifest_location,
    robot_of_manifest,
    source_identity,
    versions,
)
from jaxslip.data.manifest import _identity as _identity
from jaxslip.data.merge import MERGE_FIELDS, merge
from jaxslip.data.readers import available_keys, iter_chunks, load_rollouts
from jaxslip.data.writer import WAIT_S, DatasetWriter, wait_for_chunks
from jaxslip.data.writer import _chunk_entry as _chunk_entry
from jaxslip.files import write_json as write_json

__all__ = [
    "ALWAYS_LOADED",
    "COMPRESSION",
    "DERIVED",
    "DIGEST",
    "FORMAT_VERSION",
    "IDENTITY_KEYS",
    "MANIFEST",
    "MERGE_FIELDS",
    "REGENERATE",
    "STORED_HALF",
    "VERIFY_CHECKSUM",
    "WAIT_S",
    "DatasetWriter",
    "MemoryDataset",
    "Source",
    "available_keys",
    "check_chunk_file",
    "chunk_name",
    "derivable",
    "describe",
    "device_info",
    "file_digest",
    "iter_chunks",
    "load_manifest",
    "load_rollouts",
    "manifest_location",
    "merge",
    "read_chunk",
    "robot_of_manifest",
    "source_identity",
    "verify_chunk",
    "versions",
    "wait_for_chunks",
    "widen",
    "with_derived",
]
