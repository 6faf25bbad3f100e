"""Named errors. Every bad input raises one of these with a message that names the file or field."""

from __future__ import annotations


class EdgeGraspError(Exception):
    """Base class of every error this package raises on purpose."""


class InputError(EdgeGraspError, ValueError):
    """An argument has the wrong shape, dtype, units or value (NaN, negative width, ...)."""


class ConfigError(InputError):
    """A config field holds a value its dataclass rejects (out of range, at odds with another field); the
    message names the field and the value. An ``InputError``, so a ``ValueError`` too."""


class DatasetError(EdgeGraspError, FileNotFoundError):
    """A dataset file is missing or malformed; the message names the path."""


class SplitError(EdgeGraspError, KeyError):
    """An unknown split name was asked for."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else ""


class OutputError(EdgeGraspError):
    """An output file or folder cannot be written (a file in the way, no permission, disk full, ...);
    the message names the path."""
