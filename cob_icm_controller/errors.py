"""The package's exceptions: one base class, and the few kinds that callers tell apart.

Every error the package raises on purpose derives from :class:`CobIcmError`, so a caller
that only wants "this package refused" catches that one class. The subclasses that also
derive from a builtin (``ValueError``, ``RuntimeError``) keep working where that builtin is
caught. This module imports nothing of the package, so every layer may use it.
"""


class CobIcmError(Exception):
    """An error the package raises on purpose; its message is meant for a person."""


class ConfigError(CobIcmError, ValueError):
    """A configuration value is out of its accepted range."""


class BagError(CobIcmError, ValueError):
    """A bag, a path or a message type could not be used; the message is one line."""

    def __init__(self, message: str) -> None:
        """Keep the message on one line."""
        super().__init__(' '.join(str(message).split()))


class CliError(CobIcmError):
    """A user-facing failure of a command: printed as one line, exit status 1."""
