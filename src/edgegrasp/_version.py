"""The package version, in a module of its own so that the base layer can read it without importing
the package face (which imports the grasp and geometry layers)."""

__version__ = "0.1.0"
