"""Error types. Every error a user can cause is a :class:`BlendoptError`; the CLI
prints its one-line message and exits with status 2."""

from __future__ import annotations


class BlendoptError(Exception):
    """Base class of all user-facing errors (one-line message, exit status 2)."""


class BlendoptWarning(UserWarning):
    """A result that stands but should not be quoted as it is (the CLI prints it as ``blendopt: warning: ...``)."""


class ParameterError(BlendoptError, ValueError):
    """An impossible parameter value in a dataclass.

    Parameters
    ----------
    key : str
        Field name (dotted for nested fields), as spelled in the problem file.
    expected : str
        What a valid value looks like, with its unit.
    value : object
        The offending value.
    """

    def __init__(self, key: str, expected: str, value: object) -> None:
        self.key = key
        self.expected = expected
        self.value = value
        super().__init__(f"{key}: expected {expected}, got {value!r}")

    def prefixed(self, prefix: str) -> ParameterError:
        """Return a copy whose key is ``prefix.key``."""
        return ParameterError(f"{prefix}.{self.key}" if prefix else self.key, self.expected, self.value)


class ProblemError(BlendoptError):
    """A problem file (or cycle/track file) cannot be used: names the file and the key."""

    def __init__(self, file: str, key: str, message: str) -> None:
        self.file = file
        self.key = key
        where = f"{file}: {key}" if key else file
        super().__init__(f"{where}: {message}")
