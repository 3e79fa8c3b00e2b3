"""The one exception type for bad input."""

from __future__ import annotations


class InputError(ValueError):
    """Input that the model or a file contract refuses: a value out of range, a malformed or
    tampered file, an option that does not apply.

    The message is one line that names the file, the entry or the option, and what would be
    valid. The command line reports it with exit code 2; any other exception is a bug. It is a
    :class:`ValueError`, so code that catches ``ValueError`` keeps working.
    """
