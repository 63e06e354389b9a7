"""The package version (a leaf: ``io`` records it in every result file)."""

__version__ = "0.1.0"
