"""Benchmark build, metrics, evaluator, baselines and reports."""
