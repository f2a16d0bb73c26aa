"""Profiles are data: one JSON file per profile (``quick.json``, ``paper.json``).

:func:`load_profile` reads one, :func:`check_profile` checks every section,
:func:`build_config` turns a stage's section into its frozen configuration dataclass
(validated with ``pydantic.TypeAdapter``; an unknown key or a value out of range is one
:class:`UserError` line naming its path).

Method: docs/make.md, *Profiles*.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import json
import math
import re
import types
import typing
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Final, TypeVar

from annotated_types import Interval, Len
from typing_extensions import TypedDict

from study.errors import UserError
from study.jsonio import read_json

if TYPE_CHECKING:
    from pydantic import TypeAdapter, ValidationError

PROFILE_NAMES = ("quick", "paper")

#: section -> "module:schema" checked when the section is read; imported then, so that a
#: stage pays only for its own configuration's imports (the classifier's imports torch)
SECTIONS: Final[dict[str, str]] = {
    "synth": "pipeline.synth.episodes:SynthSection",
    "ingest": "pipeline.hands:CropConfig",
    "classifier": "pipeline.classify.config:ClassifierSection",
    "mapping": "pipeline.mapping.config:MappingConfig",
    "teleop": "pipeline.teleop.config:TeleopConfig",
    "simulate": "pipeline.simulate.config:SimulateConfig",
}

#: pydantic settings of every schema: unknown keys refused, no coercion between types (a
#: string is never a number, a number never a bool; an integer is accepted for a float, as
#: JSON has one number type), NaN and infinities refused. Validation runs in pydantic's JSON
#: mode, in which strict mode still takes JSON arrays for tuples and objects for dataclasses.
PROFILE_CONFIG: Final[dict[str, Any]] = {"extra": "forbid", "strict": True,
                                          "allow_inf_nan": False}

# ranges shared by several sections
Seed = Annotated[int, Interval(ge=0, le=2**31 - 1)]  # numpy, torch and Python RNG seeds
Jobs = Annotated[int, Interval(ge=1, le=256)]  # worker processes
Probability = Annotated[float, Interval(ge=0.0, le=1.0)]
Label = Annotated[str, Len(1, 64)]  # a short name (sensor, joint, family)


def profile_path(name: str) -> Path:
    """Path of the named profile file, or of ``name`` itself if it is a JSON file."""
    p = Path(name)
    if p.suffix == ".json" and p.is_file():
        return p
    if name not in PROFILE_NAMES:
        raise UserError(f"unknown profile {name!r}: expected one of {', '.join(PROFILE_NAMES)} "
                        "or a path to a profile .json file")
    return Path(str(resources.files("pipeline.profiles") / f"{name}.json"))


def _label(name: str) -> str:
    """How messages name a profile: the path the user gave, or ``quick.json``."""
    return name if name.endswith(".json") else f"{name}.json"


def load_profile(name: str) -> dict[str, Any]:
    """The whole profile as a dict (its ``name`` key set to ``name``).

    The file is read within :mod:`study.jsonio`'s bounds; it must be an object whose keys are
    known sections (:data:`SECTIONS`), each an object. A section's settings are checked when
    the section is read (:func:`profile_section`) or by :func:`check_profile`.
    """
    path = profile_path(name)
    label = _label(name)
    try:
        data = read_json(path, allow_nan=False)
    except UserError as exc:
        raise UserError(f"profile {exc}") from None
    if not isinstance(data, dict):
        raise UserError(f"profile {label}: expected a JSON object of sections "
                        f"({', '.join(SECTIONS)}), got {_kind(data)}")
    for key, value in data.items():
        if key == "name":  # set by this loader (a profile written back from load_profile)
            if not isinstance(value, str):
                raise UserError(f"profile {label}: name: expected a string, got {_kind(value)}")
            continue
        if key not in SECTIONS:
            raise UserError(f"profile {label}: unknown section {key!r}; expected some of "
                            f"{', '.join(SECTIONS)}")
        if not isinstance(value, dict):
            raise UserError(f"profile {label}: {key}: expected a JSON object, got "
                            f"{_kind(value)}")
    data["name"] = name
    return data


def section_schema(section: str) -> type:
    """The schema (a configuration dataclass) of a profile section."""
    module, _, attr = SECTIONS[section].partition(":")
    return getattr(importlib.import_module(module), attr)


def profile_section(name: str, section: str) -> dict[str, Any]:
    """One stage's section of a profile, checked against its schema; an absent section is a
    user error."""
    data, where = _raw_section(name, section)
    build_config(section_schema(section), data, where)
    return dict(data)


def _raw_section(name: str, section: str) -> tuple[Any, str]:
    """Section ``section`` of profile ``name``, unchecked, and its name for messages."""
    data = load_profile(name)
    if section not in data:
        raise UserError(f"profile {name!r} has no section {section!r}")
    return data[section], f"profile {_label(name)}: {section}"


_Config = TypeVar("_Config")


def load_section_config(name: str, section: str, cls: type[_Config]) -> _Config:
    """Section ``section`` of profile ``name`` (:func:`profile_section`) as the frozen
    configuration dataclass ``cls``, e.g. ``load_section_config(profile, "teleop",
    TeleopConfig)``; absent settings keep their defaults (:func:`build_config`). The section
    is validated once where ``cls`` is its schema."""
    data, where = _raw_section(name, section)
    if cls is not section_schema(section):
        build_config(section_schema(section), data, where)
    return build_config(cls, data, where)


def check_profile(name: str) -> dict[str, Any]:
    """:func:`load_profile` with every section present checked against its schema."""
    data = load_profile(name)
    for section in SECTIONS:
        if section in data:
            build_config(section_schema(section), data[section],
                         f"profile {_label(name)}: {section}")
    return data


# ----------------------------------------------------------------------------- validation

def build_config(cls: type[_Config], data: Any, where: str) -> _Config:
    """Dataclass ``cls`` from a (partial) profile section; absent settings keep their defaults.

    ``data`` is validated against ``cls``'s field types and ranges (nested dataclasses are
    nested sections; JSON lists become tuples). A wrong type, a value out of range, an unknown
    key or a non-object section is one :class:`UserError` line naming ``where`` and the
    setting's path, e.g. ``profile quick.json: ingest.size: must be >= 8 (got 0)``.
    """
    from pydantic import ValidationError

    if not isinstance(data, dict):
        raise UserError(f"{where}: expected a JSON object, got {_kind(data)}")
    try:
        text = json.dumps({"value": data}, allow_nan=True)
    except (TypeError, ValueError, RecursionError) as exc:
        raise UserError(f"{where}: not JSON data ({exc})") from None
    try:
        return _adapter(cls).validate_json(text)["value"]
    except ValidationError as exc:
        raise UserError(describe(exc, cls, where)) from None
    except UserError as exc:  # a check across settings in the dataclass's __post_init__
        msg = str(exc)
        head, _, section = where.rpartition(": ")
        if msg.startswith(where):
            raise UserError(msg) from None
        if head and msg.startswith((f"{section}.", f"{section}:", f"{section} ")):
            raise UserError(f"{head}: {msg}") from None  # the message names the section
        raise UserError(f"{where}: {msg}") from None


@functools.cache
def _adapter(cls: type) -> TypeAdapter[Any]:
    from pydantic import TypeAdapter

    box = TypedDict(f"{cls.__name__}Section", {"value": cls})  # type: ignore[misc]  # noqa: UP013
    box.__pydantic_config__ = PROFILE_CONFIG  # type: ignore[attr-defined]
    return TypeAdapter(box)


def partial(cls: type, **extra: Any) -> type:
    """Schema of a section that overrides some settings of ``cls`` (merged over other
    settings before ``cls`` is built): ``cls``'s fields and ranges, none required, no
    checks across fields; ``extra``: more keys and their types."""
    hints = typing.get_type_hints(cls, include_extras=True)
    fields = {f.name: hints[f.name] for f in dataclasses.fields(cls) if f.init}
    return TypedDict(f"Partial{cls.__name__}", {**fields, **extra},  # type: ignore[misc]
                     total=False)


_KEY: Final = re.compile(r"[A-Za-z0-9_-]{1,64}")  # a key shown as it is in a setting's path
_MESSAGES: Final[dict[str, str]] = {
    "greater_than_equal": "must be >= {ge}", "greater_than": "must be > {gt}",
    "less_than_equal": "must be <= {le}", "less_than": "must be < {lt}",
    "int_type": "expected an integer", "int_from_float": "expected an integer",
    "float_type": "expected a number", "finite_number": "expected a finite number",
    "bool_type": "expected true or false", "string_type": "expected a string",
    "literal_error": "expected {expected}", "none_required": "expected null",
    "dataclass_type": "expected a JSON object", "dict_type": "expected a JSON object",
    "typed_dict_type": "expected a JSON object", "model_type": "expected a JSON object",
    "tuple_type": "expected a JSON list", "list_type": "expected a JSON list",
    "too_short": "expected at least {min_length} item(s)",
    "too_long": "expected at most {max_length} item(s)",
    "string_too_short": "expected at least {min_length} character(s)",
    "string_too_long": "expected at most {max_length} characters",
    "missing": "missing (required)", "missing_argument": "missing (required)",
    "unexpected_keyword_argument": "unknown setting", "extra_forbidden": "unknown setting",
}


def describe(exc: ValidationError, cls: type, where: str) -> str:
    """One line for a pydantic ``ValidationError`` of :func:`build_config`'s schema."""
    errors = exc.errors(include_url=False)
    # of a union's alternatives, the one that got furthest names what is wrong
    err = max(errors, key=lambda e: len(e["loc"]))
    loc = [p for p in err["loc"][1:] if not _is_tag(p)]
    path = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" if _KEY.fullmatch(str(p))
                   else f"[{_short(str(p))}]" for p in loc)
    ctx = {k: _num(v) for k, v in (err.get("ctx") or {}).items()}
    template = _MESSAGES.get(err["type"])
    try:
        msg = template.format(**ctx) if template else err["msg"]
    except (KeyError, IndexError):
        msg = err["msg"]
    msg = msg.removeprefix("Value error, ")
    if err["type"] in ("unexpected_keyword_argument", "extra_forbidden"):
        known = _keys_at(cls, loc[:-1])
        if known:
            msg += f"; expected some of {', '.join(known)}"
    elif "input" in err and err["type"] not in ("missing", "missing_argument"):
        msg += f" (got {_short(err['input'])})"
    return f"{where}{path}: {msg}"


def _is_tag(part: str | int) -> bool:
    """Whether a pydantic location part names a union alternative, not a key."""
    return isinstance(part, str) and ("[" in part or part[:1].isupper())


def _keys_at(cls: type, loc: list[str | int]) -> list[str]:
    """The setting names of the section at ``loc`` inside schema ``cls`` (best effort)."""
    t: Any = cls
    try:
        for part in loc:
            t = _unwrap(t, part)
        t = _unwrap(t, None)
        if dataclasses.is_dataclass(t):
            return [f.name for f in dataclasses.fields(t) if f.init]
        if isinstance(t, type) and issubclass(t, dict) and hasattr(t, "__annotations__"):
            return list(typing.get_type_hints(t))
    except Exception:  # noqa: BLE001 - only a hint in a message
        return []
    return []


def _unwrap(t: Any, part: str | int | None) -> Any:
    """The type at location ``part`` (a field name, an index or None: just unwrap) of ``t``."""
    while True:
        origin = typing.get_origin(t)
        if origin is Annotated:
            t = typing.get_args(t)[0]
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(t) if a is not type(None)
                    and (dataclasses.is_dataclass(a) or typing.get_origin(a) is not None
                         or hasattr(a, "__annotations__"))]
            if not args:
                return t
            t = args[0]
        else:
            break
    if part is None:
        return t
    if isinstance(part, int):
        args = typing.get_args(t)
        return args[0] if len(args) == 2 and args[1] is Ellipsis else args[part]
    return typing.get_type_hints(t, include_extras=True)[part]


def _num(v: Any) -> Any:
    if isinstance(v, float) and math.isfinite(v) and v.is_integer() and abs(v) < 1e15:
        return int(v)
    return v


def _short(value: Any) -> str:
    text = json.dumps(value) if isinstance(value, str | int | float | bool | None) \
        else type(value).__name__ if not isinstance(value, dict | list) else _kind(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _kind(value: Any) -> str:
    """A JSON value's kind, for messages."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list | tuple):
        return "a list"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__
