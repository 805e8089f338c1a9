"""Sweeps of the hard detector over a parameter grid and scenario factors; resumable.

A sweep evaluates the hard thesis detector (eq. 4.2.9) at every point of a
Cartesian grid over (m, p, ε_p, f_c), ``jax.vmap``ped over a block of grid
points at once, on the rollouts of a dataset, and reports SPEC §9 metrics
pooled over all rollouts and over each bin of the scenario factors
(``factor_bins``: gait, trunk speed, ice μ, ...).

ε_v per grid point (``EPS_V_MODES``):

* ``"calibrated"``: per leg, the p-th percentile of stance ΔV̄ pooled over
  calibration rollouts (by default the evaluated rollouts themselves) — what
  the tuner exports;
* ``"percentile"``: each rollout's own percentile (thesis eq. 4.2.5, offline);
* ``"config"``: fixed absolute ε_v (4,) (only when p is not swept).

Resumable output (``run_sweep``): ``OUT/sweep.json`` identifies the sweep
(grid, factors, data); each block of grid points is written as
``OUT/blocks/block_NNNNN.csv`` atomically (temporary file + rename), so a
killed run leaves whole blocks only; a restart computes the missing blocks,
and ``OUT/results.csv`` is assembled from the blocks in grid order (no row
lost or duplicated). ``OUT/provenance.json`` lists the runs (devices used,
versions, blocks computed by each run).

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

from jaxslip import data, sharding
from jaxslip.detect import metrics
from jaxslip.errors import InputError
from jaxslip.tune import evaluate
from jaxslip.tune import loss as loss_mod
from jaxslip.tune.loss import Batch
from jaxslip.tune.params import Tunable

PARAM_NAMES = ("margin_m", "eps_v_percentile", "eps_p", "lowpass_cutoff_hz")
EPS_V_MODES = ("calibrated", "percentile", "config")
METRIC_COLUMNS = (*evaluate.METRIC_KEYS, "flagged_fraction", "n_events")
COLUMNS = ("point", *PARAM_NAMES, "factor", "bin", "n_rollouts", *METRIC_COLUMNS)
SPEED_EDGES_MPS = (0.0, 0.05, 0.2, 0.35, np.inf)
ICE_MU_EDGES = (0.0, 0.06, 0.09, 0.12, 0.3, np.inf)  # last bin: no ice touched


def parameter_grid(**values: Sequence[float]) -> np.ndarray:
    """Cartesian grid over the tunable parameters.

    Args:
      **values: a sequence of values for each of ``PARAM_NAMES`` (all four
        must be given; a single value fixes that parameter).

    Returns:
      (G, 4) float64 points in ``PARAM_NAMES`` order, last name fastest.
    """
    missing = [k for k in PARAM_NAMES if k not in values]
    if missing or set(values) - set(PARAM_NAMES):
        raise ValueError(f"need exactly the parameters {PARAM_NAMES}, missing {missing}")
    axes = [np.asarray(values[k], np.float64).reshape(-1) for k in PARAM_NAMES]
    return np.array(list(itertools.product(*axes)), np.float64).reshape(-1, 4)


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
            raise InputError("--factors", None, f"unknown factor {name!r} (gait, speed, ice_mu)")
    return out


class _BlockInputs(NamedTuple):
    calib: Batch
    evaluate: Batch
    bin_masks: jax.Array  # (B, N) bool
    eps_v: jax.Array  # (4,) used in "config" mode


def _point_metrics(point, inputs: _BlockInputs, dt, mode, same):
    tun = Tunable(*(point[i] for i in range(4)))
    ev = inputs.evaluate
    dv, dp = loss_mod.signals(ev, tun)
    if mode == "calibrated":
        dv_c = dv if same else loss_mod.signals(inputs.calib, tun)[0]
        contact_c = ev.contact if same else inputs.calib.contact
        eps_v = loss_mod.calibrate_eps_v(dv_c, contact_c, tun.eps_v_percentile)
        eps_v = jnp.broadcast_to(eps_v, dv.shape[:1] + (4,))
    elif mode == "percentile":
        per_rollout = jax.vmap(loss_mod.calibrate_eps_v, in_axes=(0, 0, None))
        eps_v = per_rollout(dv[:, None], ev.contact[:, None], tun.eps_v_percentile)
    else:
        eps_v = jnp.broadcast_to(inputs.eps_v, dv.shape[:1] + (4,))
    # hard flag, eq. 4.2.4 / 4.2.9 (the thresholds of thesis.detect_leg)
    flags = ev.contact & (dv > eps_v[:, None, :]) & (dp > tun.eps_p)

    def one_bin(mask):
        keep = mask[:, None, None]
        _, pooled = metrics.detection_metrics(flags & keep, ev.label & keep, ev.stance & keep, dt)
        return pooled

    return jax.lax.map(one_bin, inputs.bin_masks)


_grid_jit = jax.jit(
    jax.vmap(_point_metrics, in_axes=(0, None, None, None, None)), static_argnums=(2, 3, 4)
)


def _pad_neutral(batch: Batch, masks: np.ndarray, size: int) -> tuple[Batch, np.ndarray]:
    """Pads the rollouts to ``size`` with copies whose contact, stance and label are False."""
    n = batch.label.shape[0]
    if n == size:
        return batch, masks
    padded = Batch(batch.t, *sharding.pad_rollouts(tuple(batch[1:]), size))
    real = (np.arange(size) < n)[:, None, None]
    padded = padded._replace(
        contact=padded.contact & real, stance=padded.stance & real, label=padded.label & real
    )
    masks = np.concatenate([masks, np.zeros((masks.shape[0], size - n), bool)], axis=1)
    return padded, masks


def _place(batch: Batch, mesh: sharding.Mesh) -> Batch:
    """Rollouts split over the mesh (a no-op for arrays already placed so), ``t`` copied."""
    return Batch(
        sharding.replicate(jnp.asarray(batch.t), mesh),
        *sharding.shard_rollouts(tuple(jnp.asarray(x) for x in batch[1:]), mesh),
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
    points: np.ndarray,
    evaluate: Batch,
    calib: Batch | None = None,
    eps_v_mode: str = "calibrated",
    bin_masks: np.ndarray | None = None,
    eps_v: np.ndarray | None = None,
    mesh: sharding.Mesh | None = None,
) -> metrics.Metrics:
    """Pooled SPEC §9 metrics of the hard detector at grid points, vmapped over the points.

    Args:
      points: (G, 4) grid points (``PARAM_NAMES`` order).
      evaluate: the rollouts the metrics are counted on.
      calib: calibration rollouts for ``"calibrated"`` (default: ``evaluate``).
      eps_v_mode: one of ``EPS_V_MODES``.
      bin_masks: (B, N) bool rollout subsets (default: one subset, all rollouts).
      eps_v: (4,) absolute ε_v for ``"config"`` mode.
      mesh: rollout mesh (``jaxslip.sharding``) to split ``evaluate`` over
        (padded with neutral rollouts); ``calib`` is copied to every device.
        None or one device: unsharded.

    Returns:
      ``Metrics`` with () fields expanded to (G, B).
    """
    if eps_v_mode not in EPS_V_MODES:
        raise InputError("--eps-v-mode", None, f"must be one of {EPS_V_MODES}")
    n = evaluate.label.shape[0]
    masks = np.ones((1, n), bool) if bin_masks is None else np.asarray(bin_masks, bool)
    same = calib is None
    dt = float(evaluate.t[1] - evaluate.t[0])
    e = jnp.zeros(4) if eps_v is None else jnp.asarray(eps_v, jnp.result_type(float))
    if mesh is not None and mesh.devices.size > 1:
        ev, masks = _pad_neutral(evaluate, masks, sharding.padded_size(n, mesh))
        ev = _place(ev, mesh)
        cal = ev if same else sharding.replicate(Batch(*(jnp.asarray(x) for x in calib)), mesh)
        masks = jax.device_put(jnp.asarray(masks), sharding.rollout_sharding(mesh, axis=1))
        e = sharding.replicate(e, mesh)
    else:
        ev = Batch(*(jnp.asarray(x) for x in evaluate))
        cal = ev if same else Batch(*(jnp.asarray(x) for x in calib))
        masks = jnp.asarray(masks)
    inputs = _BlockInputs(cal, ev, masks, e)
    pts = jnp.asarray(points, jnp.result_type(float))
    return _grid_jit(pts, inputs, dt, eps_v_mode, same)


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
                "false_alarms_per_min": arr["false_alarms_per_stance_min"][g, b],
                "flagged_fraction": arr["flagged_fraction"][g, b],
            }
            rows.append(
                [str(first + g), *(f"{p:.6g}" for p in points[g]), factor, label,
                 str(int(mask.sum())), *(_cell(values[k]) for k in METRIC_COLUMNS[:-1]),
                 str(int(arr["n_events"][g, b]))]
            )  # fmt: skip
    return rows


def _csv_bytes(rows, header=True) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    if header:
        w.writerow(COLUMNS)
    w.writerows(rows)
    return buf.getvalue().encode()


def block_path(out_dir: pathlib.Path, index: int) -> pathlib.Path:
    """File of block ``index`` of a sweep."""
    return pathlib.Path(out_dir) / "blocks" / f"block_{index:05d}.csv"


def run_sweep(
    out_dir: str | os.PathLike,
    points: np.ndarray,
    evaluate: Batch,
    identity: dict,
    bins: list | None = None,
    calib: Batch | None = None,
    eps_v_mode: str = "calibrated",
    eps_v: np.ndarray | None = None,
    block_size: int = 8,
    on_block: Callable[[int, int], None] | None = None,
    mesh: sharding.Mesh | None = None,
    provenance: dict | None = None,
) -> pathlib.Path:
    """Runs (or resumes) a sweep; writes one CSV per block, then ``results.csv``.

    Args:
      out_dir: output directory (created).
      points: (G, 4) grid points.
      evaluate: rollouts to evaluate on.
      identity: JSON-able description of the sweep (data, grid, factors,
        modes); a directory holding a different sweep is refused.
      bins: ``factor_bins`` output (default: all rollouts only).
      calib: calibration rollouts (``"calibrated"`` mode; default ``evaluate``).
      eps_v_mode: one of ``EPS_V_MODES``.
      eps_v: (4,) absolute ε_v (``"config"`` mode).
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
            {**identity, "points": np.asarray(points).tolist(), "block_size": block_size,
             "bins": [[f, b, m.astype(int).tolist()] for f, b, m in bins],
             "eps_v_mode": eps_v_mode},
            default=float,
        )
    )  # fmt: skip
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
    else:
        data.write_json(spec_path, ident)
    masks = np.stack([m for _, _, m in bins])
    evaluate, masks = place_rollouts(evaluate, masks, mesh)
    n_blocks = -(-points.shape[0] // block_size)
    runs, record = _start_run(out, provenance)
    for b in range(n_blocks):
        path = block_path(out, b)
        if not path.exists():
            first = b * block_size
            block = points[first : first + block_size]
            size = block.shape[0]
            if size < block_size:  # pad so the last block does not recompile
                block = np.concatenate([block, np.repeat(block[-1:], block_size - size, 0)])
            m = grid_metrics(block, evaluate, calib, eps_v_mode, masks, eps_v, mesh)
            m = metrics.Metrics(*(np.asarray(x)[:size] for x in m))
            rows = _rows(block[:size], first, m, bins)
            data.atomic_write_bytes(path, lambda f, rows=rows: f.write(_csv_bytes(rows, False)))
            if record is not None:
                record["blocks_computed"].append(b)
                data.write_json(out / "provenance.json", {"runs": runs})
        if on_block is not None:
            on_block(b + 1, n_blocks)
    parts = [block_path(out, b).read_bytes() for b in range(n_blocks)]
    result = out / "results.csv"
    data.atomic_write_bytes(result, lambda f: f.write(_csv_bytes([]) + b"".join(parts)))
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
    data.write_json(path, {"runs": runs})
    return runs, record


def read_results(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Reads ``results.csv`` into columns (numbers as float, empty cells NaN)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = {}
    for col in COLUMNS:
        vals = [r[col] for r in rows]
        if col in ("factor", "bin"):
            out[col] = np.array(vals, dtype=object)
        else:
            out[col] = np.array([float(v) if v != "" else np.nan for v in vals])
    return out


def best_point(points: np.ndarray, f1: np.ndarray) -> int:
    """Index of the grid point with the highest F1 (NaN counts as 0; first on ties)."""
    return int(np.argmax(np.nan_to_num(np.asarray(f1, float), nan=0.0)))
