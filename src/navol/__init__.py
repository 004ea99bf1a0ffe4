"""NavOL: navigation policies trained by online imitation learning.

The package is layered; a part imports only from parts above it:
geometry -> scenes -> nav -> sim -> policy -> train / bench -> serve / viz -> cli
(docs/architecture.md; tests/test_layers.py checks every import).
"""

__version__ = "0.1.0"
