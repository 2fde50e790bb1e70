"""Exceptions that mean "a person made a mistake" (exit code 2 at the CLI)."""


class UserError(Exception):
    """A mistake in a command line, config or mission file.

    The message is one line that names the file, the field, the value and what
    is allowed; the CLI prints it without a traceback and exits with code 2.
    """


class ConfigError(UserError):
    """A configuration file that cannot be loaded or does not validate."""


class PeerError(RuntimeError):
    """A counterpart process (plant, autopilot, ESC bus) failed or went silent."""
