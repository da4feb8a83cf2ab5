"""The package version (one place: the package, the policy manifests)."""

__version__ = "0.1.0"
