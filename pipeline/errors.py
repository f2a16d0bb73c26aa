"""The user-error contract, re-exported from :mod:`study.errors` (the layer below pipeline and
analysis), so every stage raises and catches the one class."""

from study.errors import EXIT_USER_ERROR, UserError

__all__ = ["EXIT_USER_ERROR", "UserError"]
