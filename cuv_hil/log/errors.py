"""What can go wrong with a flight log, as exceptions a caller can tell apart.

The three file errors are :class:`~cuv_hil.errors.UserError`: at the command line they
print one line and exit 2. A programming mistake in what is logged is a ``ValueError``.
"""

from __future__ import annotations

from cuv_hil.errors import UserError


class LogFormatError(UserError):
    """The file cannot be read as MCAP at all: missing, empty, unreadable or not MCAP."""


class DamagedLogError(UserError):
    """An MCAP file that is truncated or corrupted; what came before the damage is readable."""

    def __init__(self, message: str, *, offset: int) -> None:
        super().__init__(message)
        self.offset = offset  # byte where the (first) damage begins


class ForeignLogError(UserError):
    """A valid MCAP file that is not a cuv-hil flight log (other profile or encodings)."""


class LogSchemaError(ValueError):
    """A message that does not fit its channel (another schema on a declared topic, non-JSON data)."""
