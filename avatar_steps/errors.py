"""The error types: bad input (one clear line on the command line) and a refused skeleton."""

from __future__ import annotations


class InputError(Exception):
    """Bad input: names the file, the field and what was expected.

    The command line prints ``str(error)`` on one line of stderr and exits
    with status 2.
    """

    def __init__(self, file, field: str, expected: str):
        self.file = str(file)
        self.field = field
        self.expected = expected
        super().__init__(f"{self.file}: {field}: {expected}")


def require(condition: bool, file, field: str, expected: str) -> None:
    """Raise :class:`InputError` unless ``condition`` holds."""
    if not condition:
        raise InputError(file, field, expected)


class SkeletonError(ValueError):
    """The hull cannot be read as one standing person; says which part was not found."""

    def __init__(self, part: str, expected: str):
        self.part = part
        self.expected = expected
        super().__init__(f"{part}: {expected}")
