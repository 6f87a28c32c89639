"""The package version (one place: the root, the provenance of results and the wheel)."""

__version__ = "0.2.0"
