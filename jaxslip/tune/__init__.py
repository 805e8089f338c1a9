"""Tuning the thesis detector against ground-truth labels; evaluation; sweeps; reports.

Public face:

* parameters: ``Tunable`` (m, p, ε_p, f_c) ↔ ``Unconstrained`` (``to_constrained``,
  ``to_unconstrained``, ``make_tunable``);
* data: ``load`` (dataset → ``Batch`` of valid rollouts, contact estimated from
  torques by default), ``split_rollouts``, ``rollout_factors``;
* tuner: ``TunerConfig``, ``tune`` (optax, jitted update step, temperature
  schedule, early stopping on the hard detector's validation F1),
  ``calibrate_float64`` and ``to_config`` (SPEC §10 export);
* evaluation: ``evaluate_config``, ``flag_metrics`` (SPEC §9, pooled and per leg);
* sweeps: ``parameter_grid``, ``grid_metrics`` (vmapped over grid points),
  ``run_sweep`` (resumable);
* dataset-level entry points of the CLI: ``tune_dataset``, ``evaluate_dataset``,
  ``sweep_dataset``.
"""

from jaxslip.tune.dataset import load, rollout_factors, split_rollouts
from jaxslip.tune.evaluate import evaluate_config, flag_metrics
from jaxslip.tune.loss import Batch
from jaxslip.tune.params import (
    Tunable,
    Unconstrained,
    make_tunable,
    to_constrained,
    to_unconstrained,
)
from jaxslip.tune.pipeline import evaluate_dataset, sweep_dataset, tune_dataset
from jaxslip.tune.sweep import grid_metrics, parameter_grid, run_sweep
from jaxslip.tune.tuner import TunerConfig, TuneResult, calibrate_float64, to_config, tune

__all__ = [
    "Batch",
    "TuneResult",
    "TunerConfig",
    "Tunable",
    "Unconstrained",
    "calibrate_float64",
    "evaluate_config",
    "evaluate_dataset",
    "flag_metrics",
    "grid_metrics",
    "load",
    "make_tunable",
    "parameter_grid",
    "rollout_factors",
    "run_sweep",
    "split_rollouts",
    "sweep_dataset",
    "to_config",
    "to_constrained",
    "to_unconstrained",
    "tune",
    "tune_dataset",
]
