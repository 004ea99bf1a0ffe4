"""Benchmark build, metrics, evaluator, baselines and reports.

Light imports only here; heavier parts (report plots, evaluator) are modules
of their own.
"""

from navol.bench.seeds import RESERVED_SEED_MIN, check_training_seeds, is_reserved_seed

__all__ = ["RESERVED_SEED_MIN", "check_training_seeds", "is_reserved_seed"]
