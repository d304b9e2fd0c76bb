"""User-facing errors.

Every error a user can cause (a bad config, a bad argument, an output directory that already
exists) is a :class:`CrestrlError`. The CLI prints its message as one line on stderr and exits
with code 2; nothing else is caught, so programming errors still show a traceback.
"""


class CrestrlError(Exception):
    """An error caused by the user's input; the message says what is wrong and what is allowed."""


class ConfigError(CrestrlError, ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


class OutputExistsError(CrestrlError, FileExistsError):
    """An output directory exists and would be overwritten."""
