"""Sweeps of any detector's hard form over a parameter grid and scenario factors; resumable.

A sweep evaluates the hard detector at every point of a Cartesian grid over
some of its scalar fields (``core.scalar_names``; for the thesis detector
m, p, ε_p, f_c), ``jax.vmap``ped over a block of grid points at once, on the
rollouts of a dataset, and reports SPEC §9 metrics pooled over all rollouts
and over each bin of the scenario factors (``factor_bins``: gait, trunk
speed, ice μ, ...).

Calibrated fields per grid point (``EPS_V_MODES``, named after the thesis's ε_v):

* ``"calibrated"``: pooled over calibration rollouts (by default the
  evaluated rollouts themselves) — what the tuner exports;
* ``"percentile"``: each rollout's own calibration (thesis eq. 4.2.5, offline);
* ``"config"``: as given by the base parameters (only when no swept field
  changes the calibration).

Resumable output (``run_sweep``): ``OUT/sweep.json`` identifies the sweep
(detector, grid, factors, data); each block of grid points is written as
``OUT/blocks/block_NNNNN.csv`` atomically (temporary file + rename), so a
killed run leaves whole blocks only; a restart computes the missing blocks,
and ``OUT/results.csv`` is assembled from the blocks in grid order (no row
lost or duplicated). ``OUT/provenance.json`` lists the runs (devices used,
versions, blocks computed by each run).

Several processes (``jaxslip.sharding.job_mesh``): every process holds the
rollouts, every block runs over the devices of all of them, and process 0
alone writes the files (it also decides which blocks a resume computes).

Several devices (``mesh``, ``jaxslip.sharding``): the evaluated rollouts are
split over a 1-D mesh on the rollout axis, padded to a multiple of the device
count with neutral rollouts (no contact, stance or label: they add nothing to
any count, threshold or metric) and the points of a block are evaluated on
all devices at once. Results equal the unsharded ones up to float32
reordering of sums.
"""

import csv
import io
import itertools
import json
import os
import pathlib
from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip import files, sharding
from jaxslip.detect import core, metrics
from jaxslip.errors import InputError
from jaxslip.tune import dataset, evaluate
from jaxslip.tune import loss as loss_mod
from jaxslip.tune.dataset import Batch, sample_interval

EPS_V_MODES = ("calibrated", "percentile", "config")
METRIC_COLUMNS = (*evaluate.METRIC_KEYS, "flagged_fraction", "n_events")
SPEED_EDGES_MPS = (0.0, 0.05, 0.2, 0.35, np.inf)
ICE_MU_EDGES = (0.0, 0.06, 0.09, 0.12, 0.3, np.inf)  # last bin: no ice touched


class Grid(NamedTuple):
    """Grid points over a detector's scalar fields.

    Attributes:
      det: the detector.
      names: the fields of the points' columns (``core.scalar_names``, in order).
      points: (G, F) float64 values, last name fastest.
      base: parameters for everything else (per-leg and calibrated fields).
    """

    det: core.Detector
    names: tuple[str, ...]
    points: np.ndarray
    base: object


def columns(names: Sequence[str]) -> tuple[str, ...]:
    """CSV columns of a sweep over ``names``."""
    return ("point", *names, "factor", "bin", "n_rollouts", *METRIC_COLUMNS)


def parameter_grid(det: core.Detector, base=None, **values: Sequence[float]) -> Grid:
    """Cartesian grid over a detector's scalar fields (and per-leg fields named in ``values``).

    Args:
      det: the detector.
      base: parameters giving the fields not in ``values`` (default: the
        detector's defaults).
      **values: a sequence of values per swept field: a scalar field
        (``core.scalar_names``), or a per-leg field, each value then set for
        all four legs.

    Returns:
      ``Grid`` over all scalar fields and the named per-leg ones (a field not
      in ``values`` takes its one value from ``base``).

    Raises:
      InputError: a name that is not a non-calibrated field of ``det``.
    """
    per_leg = [p.name for p in det.fields if p.per_leg and not p.calibrated and p.name in values]
    names = core.scalar_names(det) + tuple(per_leg)
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise InputError("sweep", unknown[0], f"not a scalar parameter of {det.name!r} "
                         f"(one of {', '.join(names)})")  # fmt: skip
    base = core.make_params(det) if base is None else base
    axes = [
        np.asarray(values[k] if values.get(k) is not None else [getattr(base, k)], np.float64)
        .reshape(-1) for k in names
    ]  # fmt: skip
    points = np.array(list(itertools.product(*axes)), np.float64).reshape(-1, len(names))
    return Grid(det, names, points, base)


def point_params(grid: Grid, point) -> object:
    """The parameters at one grid point (per-leg fields: the point's value for every leg)."""
    return grid.base._replace(**{
        n: jnp.broadcast_to(point[i], jnp.shape(getattr(grid.base, n)))
        for i, n in enumerate(grid.names)
    })  # fmt: skip


def _edges_label(lo, hi) -> str:
    return f"[{lo:g},{hi:g})"


def factor_bins(factors: dict, names: Sequence[str]) -> list[tuple[str, str, np.ndarray]]:
    """Rollout subsets per factor bin, plus ("all", "all").

    Args:
      factors: per-rollout factors (``dataset.rollout_factors``).
      names: factors to bin: ``"gait"`` (categories), ``"speed"`` (trunk speed
        bins ``SPEED_EDGES_MPS``), ``"ice_mu"`` (lowest μ touched,
        ``ICE_MU_EDGES``).

    Returns:
      list of (factor, bin, (N,) bool mask), empty bins left out.
    """
    n = len(factors["gait"])
    out = [("all", "all", np.ones(n, bool))]
    for name in names:
        if name == "gait":
            for g in sorted(set(factors["gait"].tolist())):
                out.append(("gait", g, factors["gait"] == g))
        elif name in ("speed", "ice_mu"):
            x = factors["speed_mps" if name == "speed" else "ice_mu"]
            edges = SPEED_EDGES_MPS if name == "speed" else ICE_MU_EDGES
            for lo, hi in itertools.pairwise(edges):
                mask = (x >= lo) & (x < hi)
                if mask.any():
                    out.append((name, _edges_label(lo, hi), mask))
        else:
            raise InputError("sweep", "factors", f"unknown factor {name!r} (gait, speed, ice_mu)")
    return out


class _BlockInputs(NamedTuple):
    calib: Batch
    evaluate: Batch
    bin_masks: jax.Array  # (B, N) bool
    base: object  # the detector's parameters for the fields not swept


def _point_metrics(point, inputs: _BlockInputs, det, names, dt, mode, same):
    params = point_params(Grid(det, names, None, inputs.base), point)
    ev = inputs.evaluate
    sig = loss_mod.signals(det, ev, params)
    if mode == "calibrated":
        sig_c = sig if same else loss_mod.signals(det, inputs.calib, params)
        flags = core.batch_flags(det, sig, det.calibrate(sig_c, params))
    elif mode == "percentile":

        def one(s):
            p = det.calibrate(jax.tree.map(lambda x: x[None], s), params)
            return det.flags(s, p)[0]

        flags = jax.vmap(one)(sig)
    else:
        flags = core.batch_flags(det, sig, params)

    def one_bin(mask):
        keep = mask[:, None, None]
        valid = keep & dataset.counted(ev)
        _, pooled = metrics.detection_metrics(flags, ev.label, ev.stance, dt, valid=valid)
        return pooled

    return jax.lax.map(one_bin, inputs.bin_masks)


_grid_jit = jax.jit(
    jax.vmap(_point_metrics, in_axes=(0, None, None, None, None, None, None)),
    static_argnums=(2, 3, 4, 5, 6),
)


def _pad_neutral(batch: Batch, masks: np.ndarray, size: int) -> tuple[Batch, np.ndarray]:
    """Pads the rollouts to ``size`` with inert ones (``dataset.pad``), the bin masks with False."""
    n = batch.label.shape[0]
    if n == size:
        return batch, masks
    masks = np.concatenate([masks, np.zeros((masks.shape[0], size - n), bool)], axis=1)
    return dataset.pad(batch, size), masks


def _place(batch: Batch, mesh: sharding.Mesh) -> Batch:
    """Rollouts split over the mesh (a no-op for arrays already placed so), ``t`` copied."""
    batch = dataset.to_jax(batch)
    return Batch(
        sharding.replicate(batch.t, mesh), *sharding.shard_rollouts(tuple(batch[1:]), mesh)
    )


def place_rollouts(
    evaluate: Batch, bin_masks: np.ndarray | None, mesh: sharding.Mesh | None
) -> tuple[Batch, np.ndarray | None]:
    """Pads (neutral rollouts) and splits ``evaluate`` over the mesh once, for many blocks.

    ``grid_metrics`` does the same on every call; with its output it moves
    nothing. None or one device: returned as they are.

    Returns:
      (evaluate, bin_masks), padded to a multiple of the device count.
    """
    if mesh is None or mesh.devices.size == 1:
        return evaluate, bin_masks
    n = evaluate.label.shape[0]
    masks = np.ones((1, n), bool) if bin_masks is None else np.asarray(bin_masks, bool)
    evaluate, masks = _pad_neutral(evaluate, masks, sharding.padded_size(n, mesh))
    return _place(evaluate, mesh), masks


def grid_metrics(
    grid: Grid,
    points: np.ndarray,
    evaluate: Batch,
    calib: Batch | None = None,
    eps_v_mode: str = "calibrated",
    bin_masks: np.ndarray | None = None,
    mesh: sharding.Mesh | None = None,
) -> metrics.Metrics:
    """Pooled SPEC §9 metrics of the hard detector at grid points, vmapped over the points.

    Args:
      grid: the ``Grid`` (detector, column names, base parameters).
      points: (G, F) points of that grid (e.g. a block of ``grid.points``).
      evaluate: the rollouts the metrics are counted on.
      calib: calibration rollouts for ``"calibrated"`` (default: ``evaluate``).
      eps_v_mode: one of ``EPS_V_MODES`` (calibrated fields: pooled on ``calib``,
        per rollout, or ``grid.base``'s).
      bin_masks: (B, N) bool rollout subsets (default: one subset, all rollouts).
      mesh: rollout mesh (``jaxslip.sharding``) to split ``evaluate`` over
        (padded with neutral rollouts); ``calib`` is copied to every device.
        None or one device: unsharded.

    Returns:
      ``Metrics`` with () fields expanded to (G, B).
    """
    if eps_v_mode not in EPS_V_MODES:
        raise InputError("sweep", "eps_v_mode", f"must be one of {EPS_V_MODES}")
    n = evaluate.label.shape[0]
    masks = np.ones((1, n), bool) if bin_masks is None else np.asarray(bin_masks, bool)
    same = calib is None
    dt = sample_interval(evaluate.t)
    base = core.astype(grid.base, jnp.result_type(float))
    if mesh is not None and mesh.devices.size > 1:
        ev, masks = _pad_neutral(evaluate, masks, sharding.padded_size(n, mesh))
        ev = _place(ev, mesh)
        cal = ev if same else sharding.replicate(dataset.to_jax(calib), mesh)
        masks = jax.device_put(jnp.asarray(masks), sharding.rollout_sharding(mesh, axis=1))
        base = sharding.replicate(base, mesh)
    else:
        ev = dataset.to_jax(evaluate)
        cal = ev if same else dataset.to_jax(calib)
        masks = jnp.asarray(masks)
    inputs = _BlockInputs(cal, ev, masks, base)
    pts = jnp.asarray(points, jnp.result_type(float))
    return _grid_jit(pts, inputs, grid.det, grid.names, dt, eps_v_mode, same)


def _cell(x) -> str:
    x = float(x)
    return "" if not np.isfinite(x) else f"{x:.6g}"


def _rows(points, first, m: metrics.Metrics, bins) -> list[list[str]]:
    rows = []
    arr = {k: np.asarray(v) for k, v in m._asdict().items()}
    for g in range(points.shape[0]):
        for b, (factor, label, mask) in enumerate(bins):
            values = {
                "f1": arr["f1"][g, b],
                "precision": arr["precision"][g, b],
                "recall": arr["recall"][g, b],
                "event_recall": arr["event_recall"][g, b],
                "latency_ms_median": 1e3 * arr["latency_median_s"][g, b],
                "latency_ms_p95": 1e3 * arr["latency_p95_s"][g, b],
                "false_alarms_per_min": arr["false_alarms_per_min"][g, b],
                "flagged_fraction": arr["flagged_fraction"][g, b],
            }
            rows.append(
                [str(first + g), *(f"{p:.6g}" for p in points[g]), factor, label,
                 str(int(mask.sum())), *(_cell(values[k]) for k in METRIC_COLUMNS[:-1]),
                 str(int(arr["n_events"][g, b]))]
            )  # fmt: skip
    return rows


def _csv_bytes(rows, header: tuple[str, ...] | None = None) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    if header:
        w.writerow(header)
    w.writerows(rows)
    return buf.getvalue().encode()


def block_path(out_dir: pathlib.Path, index: int) -> pathlib.Path:
    """File of block ``index`` of a sweep."""
    return pathlib.Path(out_dir) / "blocks" / f"block_{index:05d}.csv"


def run_sweep(
    out_dir: str | os.PathLike,
    grid: Grid,
    evaluate: Batch,
    identity: dict,
    bins: list | None = None,
    calib: Batch | None = None,
    eps_v_mode: str = "calibrated",
    block_size: int = 8,
    on_block: Callable[[int, int], None] | None = None,
    mesh: sharding.Mesh | None = None,
    provenance: dict | None = None,
) -> pathlib.Path:
    """Runs (or resumes) a sweep; writes one CSV per block, then ``results.csv``.

    Args:
      out_dir: output directory (created).
      grid: the ``Grid`` (detector, fields, points, base parameters).
      evaluate: rollouts to evaluate on.
      identity: JSON-able description of the sweep (data, grid, factors,
        modes); a directory holding a different sweep is refused.
      bins: ``factor_bins`` output (default: all rollouts only).
      calib: calibration rollouts (``"calibrated"`` mode; default ``evaluate``).
      eps_v_mode: one of ``EPS_V_MODES``.
      block_size: grid points evaluated at once (memory ~ block_size × data).
      on_block: progress callback ``on_block(blocks_done, blocks_total)``.
      mesh: rollout mesh to split ``evaluate`` over (``grid_metrics``).
      provenance: JSON-able record of this run (devices, versions), appended
        to ``OUT/provenance.json`` with the blocks this run computed; not
        part of the sweep's identity (a sweep may be resumed on other devices).

    Returns:
      Path of ``results.csv``.

    Raises:
      InputError: the directory holds another sweep.
    """
    out = pathlib.Path(out_dir)
    (out / "blocks").mkdir(parents=True, exist_ok=True)
    n = evaluate.label.shape[0]
    bins = bins or [("all", "all", np.ones(n, bool))]
    ident = json.loads(
        json.dumps(
            {**identity, "detector": grid.det.name, "names": list(grid.names),
             "points": np.asarray(grid.points).tolist(), "block_size": block_size,
             "base": core.as_floats(grid.det, grid.base),
             "bins": [[f, b, m.astype(int).tolist()] for f, b, m in bins],
             "eps_v_mode": eps_v_mode},
            default=float,
        )
    )  # fmt: skip
    lead = sharding.is_lead()  # several processes: all compute, process 0 writes
    spec_path = out / "sweep.json"
    if spec_path.exists():
        try:
            old = json.loads(spec_path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise InputError(str(spec_path), None, f"unreadable ({err})") from None
        if old != ident:
            raise InputError(
                str(spec_path), None, "holds a different sweep; choose another --out or delete it"
            )
    elif lead:
        files.write_json(spec_path, ident)
    masks = np.stack([m for _, _, m in bins])
    evaluate, masks = place_rollouts(evaluate, masks, mesh)
    points = grid.points
    n_blocks = -(-points.shape[0] // block_size)
    runs, record = _start_run(out, provenance if lead else None)
    # the blocks to compute: process 0's view, shared (every process joins each block)
    todo = sharding.from_lead(np.array([not block_path(out, b).exists() for b in range(n_blocks)]))
    for b in range(n_blocks):
        path = block_path(out, b)
        if todo[b]:
            first = b * block_size
            block = points[first : first + block_size]
            size = block.shape[0]
            if size < block_size:  # pad so the last block does not recompile
                block = np.concatenate([block, np.repeat(block[-1:], block_size - size, 0)])
            m = grid_metrics(grid, block, evaluate, calib, eps_v_mode, masks, mesh)
            m = metrics.Metrics(*(np.asarray(x)[:size] for x in sharding.to_host(m)))
            if not lead:
                continue
            rows = _rows(block[:size], first, m, bins)
            files.atomic_write_bytes(path, lambda f, rows=rows: f.write(_csv_bytes(rows)))
            if record is not None:
                record["blocks_computed"].append(b)
                files.write_json(out / "provenance.json", {"runs": runs})
        if on_block is not None:
            on_block(b + 1, n_blocks)
    result = out / "results.csv"
    if not lead:
        return result
    parts = [block_path(out, b).read_bytes() for b in range(n_blocks)]
    head = _csv_bytes([], columns(grid.names))
    files.atomic_write_bytes(result, lambda f: f.write(head + b"".join(parts)))
    return result


def _start_run(out: pathlib.Path, provenance: dict | None) -> tuple[list, dict | None]:
    """Appends this run's record to ``OUT/provenance.json``; returns (runs, record)."""
    if provenance is None:
        return [], None
    path = out / "provenance.json"
    runs = []
    if path.exists():
        try:
            runs = list(json.loads(path.read_text()).get("runs", []))
        except (OSError, json.JSONDecodeError, AttributeError):
            runs = []  # informative only: a damaged record is replaced
    record = json.loads(json.dumps(provenance, default=float)) | {"blocks_computed": []}
    runs.append(record)
    files.write_json(path, {"runs": runs})
    return runs, record


def read_results(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Reads ``results.csv`` into columns (numbers as float, empty cells NaN)."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        names = reader.fieldnames or []
    out = {}
    for col in names:
        vals = [r[col] for r in rows]
        if col in ("factor", "bin"):
            out[col] = np.array(vals, dtype=object)
        else:
            out[col] = np.array([float(v) if v != "" else np.nan for v in vals])
    return out


def best_point(points: np.ndarray, f1: np.ndarray) -> int:
    """Index of the grid point with the highest F1 (NaN counts as 0; first on ties)."""
    return int(np.argmax(np.nan_to_num(np.asarray(f1, float), nan=0.0)))
