"""jaxslip: slip detection for quadruped robots, simulated and tuned at scale.

Data flows one way::

    model -> simulate -> dataset -> detect -> tune -> config -> runtime

Conventions used in every module (names say frame and unit):

* Frames: ``W`` is the inertial world frame (z up). ``B`` is the base frame at
  the trunk's geometric centre, x forward, y left, z up. A suffix names the
  frame an array is expressed in: ``foot_pos_b`` is a foot position in B,
  ``foot_vel_w`` a foot velocity in W.
* Units are SI: metres, seconds, radians, newtons, newton-metres. Non-SI
  values carry their unit in the name (``lowpass_cutoff_hz``, ``latency_ms``).
* Legs are ordered LF, RF, LH, RH; joints per leg HAA, HFE, KFE; ``q`` is
  (..., 12) in that order (leg-major). Per-leg arrays are (..., 4) or
  (..., 4, 3).
* Time is the leading axis of a log, rollouts lead a dataset: (N, T, ...).
"""

import os as _os

__version__ = "0.1.0"

# XLA's CPU backend can wedge forever in block_until_ready (all worker threads
# idle in the Eigen pool) on vmapped graphs; seen here on 2-core machines in MJX
# rollouts and the contact estimate. Single-threaded Eigen avoids it (see
# PyAutoLabs/PyAutoFit#1530: 0 hangs in 12 runs vs 14 in 16). It must be set
# before JAX starts its CPU backend, i.e. before the first JAX computation; it
# does not affect GPU backends. Set JAXSLIP_KEEP_XLA_FLAGS=1 to opt out.
if not _os.environ.get("JAXSLIP_KEEP_XLA_FLAGS"):
    _flags = _os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_multi_thread_eigen" not in _flags:
        _os.environ["XLA_FLAGS"] = (_flags + " --xla_cpu_multi_thread_eigen=false").strip()

__all__ = ["__version__"]
