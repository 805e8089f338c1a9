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

__version__ = "0.1.0"

__all__ = ["__version__"]
