"""Named errors of the grasp simulator (subclasses of the package's :mod:`edgegrasp.errors`)."""

from __future__ import annotations

from edgegrasp.errors import DatasetError, InputError


class MissingModelsError(DatasetError):
    """The dataset has no ``models/NNN/textured.obj`` for an object of the scene (simulation needs meshes)."""


class TargetNotInSceneError(InputError):
    """An ``--order`` entry names an object id or name that the scene does not hold."""
