"""The one error type for bad input, so that the CLI can print one clear line."""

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
