"""Slip detectors: signals, thesis detector (hard and soft), baseline, metrics, runtime."""
