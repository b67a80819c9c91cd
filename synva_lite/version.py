"""The package version, in a module of its own so that any layer can read it without importing the
package root (which re-exports the entry points and so sits above every layer)."""

__version__ = "0.1.0"

__all__ = ["__version__"]
