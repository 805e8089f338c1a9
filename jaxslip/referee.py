"""The referee's rule: do MJX's or MuJoCo Warp's labels match C MuJoCo's? (issue 31).

The label-statistics rule (BENCHMARKS.md "Solver settings"; one rule, one
place, read by ``benchmarks/solver_labels.py``, ``benchmarks/referee.py`` and
the tests), applied to rollouts of C MuJoCo's closed loop
(``jaxslip.model.csim``: ``closed_loop``, ``foot_geom_ids`` and
``foot_normal_forces`` are importable from here too) and of the candidates:

* ``label_counts``: per rollout, from (N, T, 4) labels: valid, slip-label and
  true-contact samples, SPEC §8 events per leg;
* ``label_statistics``: per gait and leg, the slip fraction (slip-label
  samples / true-contact samples of the valid rollouts), SPEC §8 events per
  valid rollout, and the walking success (valid fraction);
* ``referee_verdict``: a candidate passes when, per gait and leg, its slip
  fraction and its events per rollout are within ``1 ± tol`` (10 %) of the
  reference's, and its valid fraction within ``valid_pp`` (1) percentage
  point of the reference's;
* ``paired_bootstrap``: the rule's ratios with a paired bootstrap 95 %
  interval over rollouts, and the reference's own sampling noise.

Importing this module loads MJX (through ``jaxslip.model.csim``).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip.detect import metrics
from jaxslip.model.csim import closed_loop, foot_geom_ids, foot_normal_forces

LEGS = ("LF", "RF", "LH", "RH")
GAITS = ("crawl", "trot")
#: The rule's defaults: ±10 % on every per-gait, per-leg ratio, 1 percentage point
#: of walking success (BENCHMARKS.md "Solver settings" says why).
TOLERANCE = 0.10
VALID_PP = 1.0
#: Per-rollout counts ``label_counts`` returns (and ``label_statistics`` reads).
COUNT_KEYS = ("valid", "slip_samples", "contact_samples", "events")
_SLACK = 1e-9  # a ratio of exactly 1 ± tol passes (float rounding of the ratio)


@functools.partial(jax.jit, static_argnames="dt")
def _event_counts(slip: jax.Array, dt: float) -> jax.Array:
    """(N, T, 4) slip labels -> (N, 4) SPEC §8 event counts."""
    ev = jax.vmap(jax.vmap(lambda s: metrics.slip_events(s, dt), in_axes=1, out_axes=1))(slip)
    starts = ev & ~jnp.concatenate([jnp.zeros_like(ev[:, :1]), ev[:, :-1]], axis=1)
    return starts.sum(1, dtype=jnp.int32)


def label_counts(slip_label, contact_true, valid, dt: float) -> dict[str, np.ndarray]:
    """Per-rollout label counts of N rollouts (what ``label_statistics`` reads).

    Args:
      slip_label: (N, T, 4) bool slip labels.
      contact_true: (N, T, 4) bool true contacts.
      valid: (N,) bool, the rollout never fell or diverged.
      dt: sample interval [s] (SPEC §8 events merge gaps and drop short runs in time).

    Returns:
      dict of ``COUNT_KEYS``: valid (N,) bool; slip_samples, contact_samples,
      events (N, 4) int64, per leg.
    """
    slip_label = np.asarray(slip_label, bool)
    return {
        "valid": np.asarray(valid, bool).reshape(-1),
        "slip_samples": slip_label.sum(1, dtype=np.int64),
        "contact_samples": np.asarray(contact_true, bool).sum(1, dtype=np.int64),
        "events": np.asarray(_event_counts(slip_label, float(dt)), np.int64),
    }


def gaits_of(arrays: dict) -> np.ndarray:
    """(N,) gait names ("crawl" / "trot") from ``gait`` (datasets) or ``is_trot`` (studies)."""
    if "gait" in arrays:
        return np.asarray(arrays["gait"]).astype(str)
    if "is_trot" in arrays:
        return np.where(np.asarray(arrays["is_trot"], bool), "trot", "crawl")
    raise KeyError("the arrays name no gait per rollout (a 'gait' or an 'is_trot' array)")


def _counts_of(arrays: dict, dt: float | None) -> dict:
    if all(k in arrays for k in COUNT_KEYS):
        return arrays
    if dt is None:
        t = np.asarray(arrays["t"])
        dt = float(t[1] - t[0])
    return label_counts(arrays["slip_label"], arrays["contact_true"], arrays["valid"], dt)


def _rule_values(counts: dict, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(slip fraction (4,), events per valid rollout (4,), valid fraction) of ``rows``.

    ``rows`` may repeat (a bootstrap draw): a repeated rollout counts as often.
    """
    valid = np.asarray(counts["valid"], bool)[rows]
    v = rows[valid]
    slip = np.asarray(counts["slip_samples"])[v].sum(0)
    contact = np.asarray(counts["contact_samples"])[v].sum(0)
    events = np.asarray(counts["events"])[v].sum(0)
    return slip / np.maximum(contact, 1), events / max(v.size, 1), float(valid.mean())


def label_statistics(arrays: dict, dt: float | None = None) -> dict[str, dict]:
    """The rule's statistics per gait and leg.

    Args:
      arrays: per rollout, either the counts of ``label_counts`` (``COUNT_KEYS``)
        or the time series ``slip_label``, ``contact_true`` (N, T, 4) and
        ``valid`` (N,) (a dataset's arrays, ``simulate_batch``'s output); and
        the gait of each rollout, ``gait`` (N,) names or ``is_trot`` (N,) bool.
      dt: the time series' sample interval [s] (default: from ``t``).

    Returns:
      {gait: stats} for each gait with rollouts: rollouts, valid_rollouts,
      valid_fraction (walking success); per leg (LF, RF, LH, RH) slip_fraction
      (slip-label samples / true-contact samples of the valid rollouts),
      events_per_rollout (SPEC §8 events per valid rollout), and the sums
      they come from (slip_samples, contact_samples, events).
    """
    counts = _counts_of(arrays, dt)
    gaits = gaits_of(arrays)
    valid = np.asarray(counts["valid"], bool)
    out = {}
    for name in GAITS:
        rows = np.flatnonzero(gaits == name)
        if rows.size == 0:
            continue
        frac, events, valid_fraction = _rule_values(counts, rows)
        v = rows[valid[rows]]
        out[name] = {
            "rollouts": int(rows.size),
            "valid_rollouts": int(v.size),
            "valid_fraction": valid_fraction,
            "slip_fraction": frac.tolist(),
            "events_per_rollout": events.tolist(),
            "slip_samples": np.asarray(counts["slip_samples"])[v].sum(0).tolist(),
            "contact_samples": np.asarray(counts["contact_samples"])[v].sum(0).tolist(),
            "events": np.asarray(counts["events"])[v].sum(0).tolist(),
        }
    return out


def ratio(cur, ref) -> np.ndarray:
    """The ratio cur / ref elementwise; 1 where both are 0, inf where only ref is 0."""
    cur, ref = np.asarray(cur, float), np.asarray(ref, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = cur / ref
    return np.where(ref > 0, r, np.where(cur > 0, np.inf, 1.0))


def finite_or_none(x) -> list:
    """A flat list of floats, None where not finite (JSON has no inf)."""
    return [None if not np.isfinite(v) else float(v) for v in np.ravel(x)]


def referee_verdict(
    candidate: dict, reference: dict, tol: float = TOLERANCE, valid_pp: float = VALID_PP
) -> dict:
    """The rule: does a candidate's ``label_statistics`` match the reference's?

    Per gait and leg, the candidate's slip fraction and events per rollout
    must each be within ``1 ± tol`` of the reference's (a leg where both are 0
    has ratio 1; where only the reference's is 0, the ratio is infinite: a
    fail), and per gait its valid fraction within ``valid_pp`` percentage
    points of the reference's. A gait one side has and the other lacks fails.

    Args:
      candidate: ``label_statistics`` of the candidate (MJX, Warp, a solver setting).
      reference: ``label_statistics`` of the reference (the C closed loop) on the
        same rollouts.
      tol: relative tolerance of the per-leg ratios.
      valid_pp: tolerance of the valid fraction [percentage points].

    Returns:
      {"pass", "tolerance", "valid_pp", "gaits": {gait: {"pass",
      "slip_fraction_ratio" (4, None: infinite), "events_ratio" (4),
      "valid_fraction_diff_pp" (candidate - reference), "failures" (list of
      what failed, in words)}}}.
    """
    gaits = {}
    for name in [g for g in GAITS if g in candidate or g in reference]:
        if name not in candidate or name not in reference:
            missing = "candidate" if name not in candidate else "reference"
            gaits[name] = {"pass": False, "failures": [f"no {missing} rollouts of {name}"]}
            continue
        c, r = candidate[name], reference[name]
        r_slip = ratio(c["slip_fraction"], r["slip_fraction"])
        r_ev = ratio(c["events_per_rollout"], r["events_per_rollout"])
        diff_pp = 100.0 * (c["valid_fraction"] - r["valid_fraction"])
        failures = [
            f"{what} {leg}: ratio {x:.3f}"
            for what, rs in (("slip fraction", r_slip), ("events per rollout", r_ev))
            for leg, x in zip(LEGS, rs, strict=True)
            if not abs(x - 1.0) <= tol + _SLACK
        ]
        if not abs(diff_pp) <= valid_pp + _SLACK:
            failures.append(f"valid fraction: {diff_pp:+.2f} pp")
        gaits[name] = {
            "pass": not failures,
            "slip_fraction_ratio": finite_or_none(r_slip),
            "events_ratio": finite_or_none(r_ev),
            "valid_fraction_diff_pp": diff_pp,
            "failures": failures,
        }
    return {
        "pass": bool(gaits) and all(g["pass"] for g in gaits.values()),
        "tolerance": tol,
        "valid_pp": valid_pp,
        "gaits": gaits,
    }


def paired_bootstrap(
    candidates: dict[str, dict], reference: dict, boot: int = 500, seed: int = 0
) -> dict:
    """The rule's ratios with a paired bootstrap over rollouts, and the reference's noise.

    Every candidate and the reference hold the same rollouts in the same order
    (same seeds); a draw resamples rollouts of one gait with replacement and
    takes the same rows of each. The draws are made per gait, crawl first, from
    one ``numpy.random.default_rng(seed)``, and shared by every candidate.

    Args:
      candidates: {name: per-rollout counts (``label_counts`` plus ``gait`` or
        ``is_trot``)}.
      reference: the reference's counts, same rollouts.
      boot: bootstrap draws.
      seed: seed of the draws.

    Returns:
      {"reference_noise": {gait: {"slip_fraction_rel_se", "events_rel_se"}} (4 each:
      bootstrap standard error / value, what another seed would change),
      "candidates": {name: {gait: {"slip_fraction_ratio_ci95", "events_ratio_ci95"}}}
      (4 [lo, hi] pairs each, None where infinite)}.
    """
    rng = np.random.default_rng(seed)
    gaits = gaits_of(reference)
    out = {"reference_noise": {}, "candidates": {name: {} for name in candidates}}
    for name in GAITS:
        idx = np.flatnonzero(gaits == name)
        if idx.size == 0:
            continue
        draws = [rng.choice(idx, idx.size) for _ in range(boot)]
        ref_b = [_rule_values(reference, b) for b in draws]
        ref = _rule_values(reference, idx)
        se = [np.std([r[j] for r in ref_b], 0) / np.maximum(ref[j], 1e-12) for j in (0, 1)]
        out["reference_noise"][name] = {
            "slip_fraction_rel_se": se[0].tolist(),
            "events_rel_se": se[1].tolist(),
        }
        for cname, counts in candidates.items():
            cur_b = [_rule_values(counts, b) for b in draws]
            rs = np.array([ratio(c[0], r[0]) for c, r in zip(cur_b, ref_b, strict=True)])
            re_ = np.array([ratio(c[1], r[1]) for c, r in zip(cur_b, ref_b, strict=True)])
            with np.errstate(invalid="ignore"):  # inf - inf between two infinite draws
                ci = [np.percentile(x, [2.5, 97.5], axis=0).T for x in (rs, re_)]
            out["candidates"][cname][name] = {
                "slip_fraction_ratio_ci95": [finite_or_none(x) for x in ci[0]],
                "events_ratio_ci95": [finite_or_none(x) for x in ci[1]],
            }
    return out


__all__ = [
    "COUNT_KEYS",
    "GAITS",
    "LEGS",
    "TOLERANCE",
    "VALID_PP",
    "closed_loop",
    "finite_or_none",
    "foot_geom_ids",
    "foot_normal_forces",
    "gaits_of",
    "label_counts",
    "label_statistics",
    "paired_bootstrap",
    "ratio",
    "referee_verdict",
]
