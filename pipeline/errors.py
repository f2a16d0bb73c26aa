"""The user-error contract, re-exported from :mod:`study.errors` (the layer below pipeline and
analysis), so every stage raises and catches the one class.

Deprecated second name: import :mod:`study.errors`. Kept only while pipeline/live/*,
pipeline/teleop/cli.py, pipeline/teleop/sources.py and bench/live.py still import it."""

from study.errors import EXIT_USER_ERROR, UserError

__all__ = ["EXIT_USER_ERROR", "UserError"]
