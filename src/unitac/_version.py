"""The package version (a leaf module, so that any layer may record it without importing the
top-level package, which imports every layer)."""

__version__ = "0.1.0"
