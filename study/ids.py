"""The one id rule: participant and episode ids are safe single path components.

An id becomes a folder or file name (``dataset/participants/<id>/``, ``<participant>_<episode>
.mcap``, ``maps/<id>.json``), so it is 1-64 ASCII letters, digits, '_' or '-', starting with a
letter or a digit: no separator, no '.', no '..', no hidden file, no whitespace or newline,
and none of the device names Windows reserves. The study's own ids (p1-p5, sim01, syn01)
and users' ids (``subject-07``, ``lab_A3``) pass; ids are pseudonyms, never names (a rule of
the study protocol that no pattern can check).
"""

from __future__ import annotations

import re
from typing import Final

from study.errors import UserError

#: The id pattern (matched in full: a trailing newline is refused too).
ID_RE: Final[re.Pattern[str]] = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")
ID_FORM: Final[str] = "1-64 letters, digits, '_' or '-', starting with a letter or digit"
_RESERVED: Final[frozenset[str]] = frozenset(
    ["con", "prn", "aux", "nul", *(f"com{i}" for i in range(10)),
     *(f"lpt{i}" for i in range(10))])


def is_id(value: object) -> bool:
    """Whether ``value`` is an id of the documented form."""
    return (isinstance(value, str) and ID_RE.fullmatch(value) is not None
            and value.lower() not in _RESERVED)


def check_id(kind: str, value: object) -> str:
    """Return ``value`` if it is a safe id, else raise :class:`UserError` naming ``kind``."""
    if not is_id(value):
        raise UserError(f"invalid {kind} id {value!r}: expected {ID_FORM} (e.g. p1, sim01, "
                        "subject-07)")
    return value  # type: ignore[return-value]


def check_participant_id(value: object) -> str:
    """Return ``value`` if it is a participant id, else raise :class:`UserError`."""
    return check_id("participant", value)


def natural_key(pid: str) -> tuple[str, int, str]:
    """Sort key of an id: p2 before p10 (a trailing number sorts by value)."""
    head = pid.rstrip("0123456789")
    return head, int(pid[len(head):] or 0), pid
