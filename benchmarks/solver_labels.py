"""Paired comparison of label statistics between solver settings (from ``bench_simulate --study``).

Reads the per-rollout counts that ``bench_simulate.py --study-out`` wrote
(same seeds for every setting) and, per gait and leg, compares each setting
with ``--ref``: walking success (valid fraction), slip-label fraction of
true-contact samples and SPEC §8 events per valid rollout, as ratios with a
paired bootstrap 95 % interval over rollouts; and the sampling noise of the
reference's own statistics (bootstrap relative standard error), i.e. what
another seed would change. A setting passes when every per-gait, per-leg
ratio is within ``1 ± --tol`` and its valid fraction within ``--valid-pp``
percentage points of the reference's. The rule and the bootstrap are
``jaxslip.referee``'s (``label_statistics``, ``referee_verdict``,
``paired_bootstrap``), the ones ``benchmarks/referee.py`` applies against C MuJoCo.

    python benchmarks/solver_labels.py study.npz --ref 4:8 --out labels.json
"""

import argparse
import json

import numpy as np

from jaxslip import referee as csim


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study")
    ap.add_argument("--ref", default="4:8")
    ap.add_argument("--tol", type=float, default=csim.TOLERANCE)
    ap.add_argument("--valid-pp", type=float, default=csim.VALID_PP)
    ap.add_argument("--boot", type=int, default=500)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    d = dict(np.load(args.study))
    names = sorted({k.split("/")[0] for k in d if "/" in k})
    counts = {
        name: {"is_trot": d["is_trot"], **{k: d[f"{name}/{k}"] for k in csim.COUNT_KEYS}}
        for name in names
    }
    stats = {name: csim.label_statistics(c) for name, c in counts.items()}
    ref = stats[args.ref]
    boot = csim.paired_bootstrap(counts, counts[args.ref], args.boot, seed=0)
    out = {"ref": args.ref, "tolerance": args.tol, "valid_pp": args.valid_pp, "settings": {}}
    for name in names:
        verdict = csim.referee_verdict(stats[name], ref, args.tol, args.valid_pp)
        entry = out["settings"][name] = {"pass": verdict["pass"]}
        for gait in csim.GAITS:
            if gait not in ref:
                continue
            cur, r, v = stats[name][gait], ref[gait], verdict["gaits"][gait]
            ci = boot["candidates"][name][gait]
            entry[gait] = {
                "rollouts": cur["rollouts"],
                "valid_fraction": cur["valid_fraction"],
                "valid_fraction_ref": r["valid_fraction"],
                "slip_fraction": cur["slip_fraction"],
                "slip_fraction_ref": r["slip_fraction"],
                "slip_fraction_ratio": v["slip_fraction_ratio"],
                "slip_fraction_ratio_ci95": ci["slip_fraction_ratio_ci95"],
                "events_per_rollout": cur["events_per_rollout"],
                "events_per_rollout_ref": r["events_per_rollout"],
                "events_ratio": v["events_ratio"],
                "events_ratio_ci95": ci["events_ratio_ci95"],
                "ref_sampling_noise": boot["reference_noise"][gait],
                "failures": v["failures"],
            }
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=2)
    for name, e in out["settings"].items():
        print(f"{name} vs {args.ref}: {'PASS' if e['pass'] else 'FAIL'}")
        for gait in csim.GAITS:
            if gait not in e:
                continue
            g = e[gait]
            print(
                f"  {gait:5s} valid {g['valid_fraction']:.4f} (ref {g['valid_fraction_ref']:.4f})"
                "  slip ratio "
                + " ".join(_f(x) for x in g["slip_fraction_ratio"])
                + "  events ratio "
                + " ".join(_f(x) for x in g["events_ratio"])
                + "  ref noise (rel SE) slip "
                + " ".join(f"{x:.3f}" for x in g["ref_sampling_noise"]["slip_fraction_rel_se"])
            )


def _f(x):
    return "inf" if x is None else f"{x:.3f}"


if __name__ == "__main__":
    main()
