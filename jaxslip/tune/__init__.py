"""Tuning the thesis detector against ground-truth labels; sweeps; reports."""
