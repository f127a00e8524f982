"""The few exception types of quadswarm; ``cli.py`` catches them in one place.

Every user-facing failure is one of these, carrying a message that names the
file, the key path, the bad value and what is allowed. ``cli.py`` prints the
message and exits with code 2 (bad input) without a traceback.
"""

from __future__ import annotations

#: characters of a user's value quoted in a message (the rest is counted, not shown)
QUOTE_CHARS = 200


def short(value: object, limit: int = QUOTE_CHARS) -> str:
    """``repr(value)`` cut to ``limit`` characters, saying how long it was.

    Every message that quotes a user's value goes through this, so a 50 MB
    value or an expanded alias is never echoed back whole.
    """
    try:
        text = repr(value)
    except RecursionError:
        return f"<a {type(value).__name__} nested too deeply to show>"
    return clip(text, limit)


def clip(text: str, limit: int = QUOTE_CHARS) -> str:
    """``text`` cut to ``limit`` characters, saying how long it was."""
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text):,} characters)"


class QuadswarmError(Exception):
    """Base class of every error that quadswarm reports to a user."""

    exit_code = 2


class ConfigError(QuadswarmError):
    """A configuration (YAML file, ``--set`` override, or value) is invalid.

    Parameters
    ----------
    message:
        What is wrong and what is allowed.
    path:
        Dotted key path inside the config (``"pso.particles"``), if known.
    source:
        The file the config came from, if any.
    """

    def __init__(self, message: str, path: str | None = None, source: str | None = None):
        self.message = message
        self.path = path
        self.source = source
        super().__init__(self.render())

    def render(self) -> str:
        where = ": ".join(p for p in (self.source, self.path) if p)
        return f"{where}: {self.message}" if where else self.message


class ResultFileError(QuadswarmError):
    """A result file is missing, not a quadswarm file, partial, or of the wrong kind."""


class BudgetError(QuadswarmError):
    """A run would need more memory than allowed (checked before anything runs)."""


class OutputError(QuadswarmError):
    """An output path cannot be written: not writable, a directory or device, locked by
    another writer, or a write failed (disk full, quota, read-only); nothing half-written
    is left and the message says how to resume."""
