"""Benchmark build, metrics, evaluator, baselines and reports.

Light imports only here; heavier parts (report plots, evaluator) are modules
of their own. The reserved benchmark seeds live in :mod:`navol.seeds` (training
uses them too) and are re-exported here.
"""

from navol.seeds import RESERVED_SEED_MIN, check_training_seeds, is_reserved_seed

__all__ = ["RESERVED_SEED_MIN", "check_training_seeds", "is_reserved_seed"]
