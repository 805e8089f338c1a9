"""Closed-loop check of solver settings on the layouts that tests/test_simulate.py checks.

One-step agreement (``solver_agreement.py``) starts every step from a
converged state; in a rollout each step starts from the last one's solution,
so a setting must also be checked in the closed loop. For each setting
``ITERS:LS`` this runs, for 6 s with the controller in the loop, crawl-one,
trot-multi and a trot on uniform ground (mu 0.9), and prints per rollout
whether it stayed upright, the slip-labelled samples per leg after the start
transient, the slip fraction of contact samples on uniform ground (false
slips; tests/test_simulate.py wants < 0.05 per leg) and the contact fractions.
``--robot NAME|SPEC`` (default hyq): the robot (its presets, and the uniform-ground trot
at the middle of its trot speed range, ``flat_trot_speed``: HyQ's 0.3 m/s).
CPU is enough (one MJX compile per setting):

    JAX_PLATFORMS=cpu python benchmarks/solver_closed_loop.py 4:8 2:4 1:5 --out cl.json
"""

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

START_S = 0.6  # the start transient left out [s], as in tests/test_simulate.py


def flat_trot_speed(robot) -> float:
    """The uniform-ground trot's speed [m/s]: HyQ's 0.3 m/s, Froude-scaled to the robot."""
    lo, hi = robot.defaults.trot_speed_mps
    return lo + 0.5 * (hi - lo)  # HyQ: 0.1-0.5 -> 0.3


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("settings", nargs="+", help="ITERS:LS")
    ap.add_argument("--robot", default="hyq", help="a shipped robot (hyq, go1) or a spec file")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()

    import _csim

    from jaxslip import data, robots
    from jaxslip.model import scenarios, simulate

    robot = robots.load(args.robot)

    def preset(name):
        return _csim.unbatch(scenarios.rollout_params(robot, name, 0, np.array([0])))

    layouts = {
        "crawl-one": preset("crawl-one"),
        "trot-multi": preset("trot-multi"),
        "trot-flat": _csim.unbatch(
            scenarios.uniform_ground(robot, "trot", flat_trot_speed(robot), 0.9)
        ),
    }
    params = jax.tree.map(lambda *x: jnp.stack(x), *layouts.values())
    keys = scenarios.sim_keys(0, np.arange(len(layouts)))
    n_steps = int(round(args.seconds / robot.timestep_s))
    start = int(round(START_S / robot.timestep_s))
    result = {"date": time.strftime("%Y-%m-%d"), "versions": data.versions(),
              "robot": robot.ref,
              "device": data.device_info(), "layouts": list(layouts), "settings": []}  # fmt: skip
    for setting in args.settings:
        it, ls = (int(x) for x in setting.split(":"))
        model = robot.mj_model()
        model.opt.iterations, model.opt.ls_iterations = it, ls
        t0 = time.time()
        out = simulate.simulate_batch(
            robot, simulate.make_model(robot, model), params, keys, n_steps, chunk_steps=250,
            fields=("slip_label", "contact_true"),
        )  # fmt: skip
        lab, con = out["slip_label"][:, start:], out["contact_true"][:, start:]
        row = {
            "setting": setting,
            "wall_s": round(time.time() - t0, 1),
            "valid": dict(zip(layouts, out["valid"].tolist(), strict=True)),
            "slip_samples_per_leg": dict(zip(layouts, lab.sum(1).tolist(), strict=True)),
            "flat_trot_slip_fraction": (lab[2].sum(0) / np.maximum(con[2].sum(0), 1)).tolist(),
            "contact_fraction": dict(zip(layouts, con.mean(1).round(3).tolist(), strict=True)),
        }
        result["settings"].append(row)
        print(json.dumps(row), flush=True)
        if args.out:
            Path(args.out).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
