"""Errors the CLI reports as one line with exit status 2."""
from fracture import FractureError


class UsageError(Exception):
    """Bad command-line input, scenario file or asset: the message says what is wrong and what would be right."""


class ScenarioError(UsageError):
    """A scenario file that cannot be run as written."""


__all__ = ["UsageError", "ScenarioError", "FractureError"]
