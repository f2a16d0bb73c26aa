"""The one exception type that means "the user gave us bad input".

Every CLI catches :class:`UserError`, prints its message as one line on stderr and exits
with code 2. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

EXIT_USER_ERROR = 2


class UserError(Exception):
    """Bad input from the user: a file, an argument or a recording that cannot be used.

    The message must say what is wrong, where, and what was expected, on one line.
    """
