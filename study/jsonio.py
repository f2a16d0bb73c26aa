"""Bounded JSON reading: every JSON file a user can hand us goes through :func:`read_json`.

The standard library's parser recurses once per nesting level and turns digit strings of any
length into integers, so a hostile file can raise ``RecursionError`` or ``ValueError`` (over
4,300 digits) or exhaust memory. Here the size, the nesting depth and the length of every
number are checked first, in one linear scan, and anything else that goes wrong while
parsing (bad UTF-8, a BOM) is a :class:`UserError` naming the file. ``NaN`` and ``Infinity``,
which JSON lacks but Python's writer emits (the project's own maps and records hold them), are
read as floats unless ``allow_nan=False`` (profiles, whose values must be finite).
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any, Final

from study.errors import UserError

#: Largest JSON file read, in bytes (participant, body, model, map, profile, record files).
MAX_JSON_BYTES: Final[int] = 64 * 1024 * 1024
#: Deepest nesting of arrays and objects accepted (the project's own files use at most 6).
MAX_JSON_DEPTH: Final[int] = 64
#: Longest run of digits in one number (a float64 needs at most 17 significant digits).
MAX_NUMBER_DIGITS: Final[int] = 40

_STRING_OR_BRACKET = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{}]', re.S)
_LONG_NUMBER = re.compile(rf"\d{{{MAX_NUMBER_DIGITS + 1},}}")
_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.S)


def check_json_text(text: str, where: str, max_depth: int = MAX_JSON_DEPTH) -> None:
    """Raise :class:`UserError` if ``text`` nests deeper than ``max_depth`` or holds a number
    with more than :data:`MAX_NUMBER_DIGITS` digits (strings are skipped, so neither count
    brackets or digits inside them)."""
    depth = 0
    for m in _STRING_OR_BRACKET.finditer(text):
        tok = m.group()
        if tok in "[{":
            depth += 1
            if depth > max_depth:
                raise UserError(f"{where}: JSON nested deeper than {max_depth} levels")
        elif tok in "]}":
            depth -= 1
    if _LONG_NUMBER.search(_STRING.sub('""', text)):
        raise UserError(f"{where}: JSON number with more than {MAX_NUMBER_DIGITS} digits")


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def parse_json(text: str, where: str, max_depth: int = MAX_JSON_DEPTH,
               allow_nan: bool = True) -> Any:
    """Parse JSON ``text`` with the bounds of :func:`check_json_text`; with ``allow_nan``
    False, NaN and Infinity are refused."""
    check_json_text(text, where, max_depth)
    try:
        if allow_nan:
            return json.loads(text)
        return json.loads(text, parse_constant=_refuse_constant)
    except (json.JSONDecodeError, ValueError, RecursionError) as exc:
        raise UserError(f"{where}: not valid JSON ({exc})") from None


def read_json(path: str | os.PathLike[str], max_bytes: int = MAX_JSON_BYTES,
              max_depth: int = MAX_JSON_DEPTH, allow_nan: bool = True) -> Any:
    """Read the JSON file ``path`` (UTF-8) within the size, depth and number bounds.

    A missing or unreadable file, a folder, a file over ``max_bytes``, text that is not UTF-8
    and invalid JSON are each a :class:`UserError` of one line naming ``path``.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise UserError(f"{path}: is a folder, expected a JSON file") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise UserError(f"{path}: larger than {max_bytes // (1024 * 1024)} MiB, "
                        "not a JSON file this project reads")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not UTF-8 text (byte {exc.start}); save the file as UTF-8"
                        ) from None
    if text.startswith("\ufeff"):
        raise UserError(f"{path}: starts with a byte-order mark; save the file as UTF-8 "
                        "without BOM")
    return parse_json(text, str(path), max_depth, allow_nan)


def read_json_object(path: str | os.PathLike[str], **bounds: Any) -> dict[str, Any]:
    """:func:`read_json` for files whose top level must be an object."""
    data = read_json(path, **bounds)
    if not isinstance(data, dict):
        raise UserError(f"{path}: expected a JSON object at the top level, got "
                        f"{type(data).__name__}")
    return data
