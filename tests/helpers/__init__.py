"""Helpers shared by several test folders, imported as ``helpers.<module>`` (``tests/`` is on the path:
``pythonpath`` in pyproject.toml); nothing is loaded by file path."""
