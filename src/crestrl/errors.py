"""User-facing errors.

Every error a user can cause (a bad config, a bad argument, an output directory that already
exists) is a :class:`CrestrlError`. The CLI prints its message as one line on stderr and exits
with code 2; nothing else is caught, so programming errors still show a traceback.
"""


class CrestrlError(Exception):
    """An error caused by the user's input; the message says what is wrong and what is allowed."""


class ConfigError(CrestrlError, ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


class StartError(ConfigError):
    """The cells cannot be placed as the config asks: too many for the start region to hold
    without overlap within ``start.max_tries`` draws."""


class OutputExistsError(CrestrlError, FileExistsError):
    """An output directory exists and would be overwritten."""


def escaped(text: str) -> str:
    """``text`` with its non-printable characters (terminal escapes, newlines, bidi controls)
    written as ``repr`` writes them: safe to print on a terminal, and on one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def shown(value: object, limit: int = 80, *, bare: bool = False) -> str:
    """``value`` as an error message may echo it: its ``repr`` (a string without its quotes
    when ``bare``, e.g. a key name), :func:`escaped`, and cut to at most ``limit``
    characters, so what a user typed can neither drive the terminal nor flood it."""
    try:
        text = value if bare and isinstance(value, str) else repr(value)
    except (RecursionError, ValueError):  # nested thousands deep; an int of 5000 digits
        text = f"<a {type(value).__name__} too large to show>"
    text = escaped(text)
    return text if len(text) <= limit else text[: limit - 3] + "..."
