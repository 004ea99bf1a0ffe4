"""Multi-arm experiments over training and the benchmark: arms, seeds, same-compute accounting,
resumable stages and generated reports (``navol reproduce``). The one part that imports both
``navol.train`` and ``navol.bench``.
"""
