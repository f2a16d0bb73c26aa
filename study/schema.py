"""The participant folder contract: its files and the validation rules of each.

A participant folder (see ``docs/study.md``) holds ``participant.json``, ``trials.csv`` and
optionally ``likert.csv`` and a calibration recording. Readers here return tidy
DataFrames or raise :class:`study.errors.UserError` naming the file, the row and the rule
(the rule's name in brackets, as listed in ``docs/study.md``). Ids follow
:mod:`study.ids`, the words :mod:`study.vocabulary`.
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path
from typing import Any, Final, Literal

import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from study.errors import UserError
from study.ids import ID_FORM, ID_RE, check_participant_id, is_id
from study.jsonio import read_json
from study.vocabulary import (
    ATOMIC_MOVES,
    EXPECTED_SOURCES,
    FREE_TEXT,
    LIKERT_RANGE,
    MAPPINGS,
    MAX_ATTEMPTS,
    OUTCOMES,
    QUESTIONS,
    SHORT,
    SOURCES,
    TASKS,
    source_label,
)

__all__ = ["ATOMIC_MOVES", "CALIBRATION_RE", "EXPECTED_SOURCES", "FREE_TEXT", "ID_FORM",
           "ID_RE", "LIKERT_COLUMNS",
           "LIKERT_FILE", "LIKERT_RANGE", "MAPPINGS", "MAX_ATTEMPTS", "OUTCOMES",
           "PARTICIPANT_FILE", "QUESTIONS", "SCHEMA_VERSION", "SHORT", "SOURCES", "TASKS",
           "TRIALS_FILE", "TRIAL_COLUMNS", "ParticipantInfo", "check_participant_id",
           "source_label",
           "read_likert", "read_participant_json", "read_trials"]

SCHEMA_VERSION: Final[int] = 1

PARTICIPANT_FILE: Final[str] = "participant.json"
TRIALS_FILE: Final[str] = "trials.csv"
LIKERT_FILE: Final[str] = "likert.csv"
TRIAL_COLUMNS: Final[tuple[str, ...]] = ("task", "mapping", "attempt", "outcome", "duration_s")
LIKERT_COLUMNS: Final[tuple[str, ...]] = ("mapping", "question", "answer")
CALIBRATION_RE: Final[re.Pattern[str]] = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}\.mcap")
#: Numbers in the CSV files are plain ASCII decimals: Python's int() and float() also take
#: "1_000", Arabic-Indic or full-width digits, "inf" and "nan", which no spreadsheet writes
#: and which would hide a typo; matched in full (a trailing newline is refused too).
INTEGER_RE: Final[re.Pattern[str]] = re.compile(r"[-+]?[0-9]{1,18}")
NUMBER_RE: Final[re.Pattern[str]] = re.compile(
    r"[-+]?(?:[0-9]{1,30}(?:\.[0-9]{0,30})?|\.[0-9]{1,30})(?:[eE][-+]?[0-9]{1,3})?")


class ParticipantInfo(BaseModel):
    """``participant.json``: who the participant is (pseudonymously) and where data came from."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    schema_version: Literal[1] = SCHEMA_VERSION  # the JSON integer 1 (not 1.0, not true)
    id: str  # a study.ids id, equal to the folder name
    source: Literal["real", "simulated", "example"]  # study.vocabulary.SOURCES
    # Where the data comes from: a citation, a lab protocol, or the simulator and its seed.
    provenance: str | dict[str, Any]
    # Order in which the participant used the mappings, e.g. ["NA-PM", "TPS-PM"]; None: unknown.
    mapping_order: tuple[Literal["NA-PM", "TPS-PM"], ...] | None = None
    # Optional answers to the discursive questions Q3-Q5 (paper §7.2), free text.
    free_text: dict[Literal["Q3", "Q4", "Q5"], str] = Field(default_factory=dict)
    # Optional calibration recording in this folder (an MCAP episode of kind "calibration").
    calibration: str | None = None
    notes: str = ""

    @field_validator("schema_version", mode="before")
    @classmethod
    def _version(cls, v: Any) -> Any:
        if type(v) is not int:  # pydantic's lax mode would take 1.0 and true for 1
            raise ValueError(f"must be the integer {SCHEMA_VERSION}")
        return v

    @field_validator("id")
    @classmethod
    def _id(cls, v: str) -> str:
        if not is_id(v):
            raise ValueError(f"must be {ID_FORM}")
        return v

    @field_validator("provenance")
    @classmethod
    def _provenance(cls, v: str | dict[str, Any]) -> str | dict[str, Any]:
        if not v or (isinstance(v, str) and not v.strip()):
            raise ValueError("must say where the data comes from (non-empty)")
        return v

    @field_validator("mapping_order")
    @classmethod
    def _order(cls, v: tuple[str, ...] | None) -> tuple[str, ...] | None:
        if v is not None and sorted(v) != sorted(MAPPINGS):
            raise ValueError(f"must list each of {', '.join(MAPPINGS)} once")
        return v

    @field_validator("calibration")
    @classmethod
    def _calibration(cls, v: str | None) -> str | None:
        if v is not None and CALIBRATION_RE.fullmatch(v) is None:
            raise ValueError("must be a plain file name in the participant folder ending in .mcap")
        return v


def read_participant_json(path: Path) -> ParticipantInfo:
    """Parse and validate ``participant.json``."""
    if not path.is_file():
        raise UserError(f"{path}: missing (every participant folder needs {PARTICIPANT_FILE})")
    raw = read_json(path)  # bounded: size, nesting depth, number length; UTF-8; no NaN
    if not isinstance(raw, dict):
        raise UserError(f"{path}: expected a JSON object")
    try:
        return ParticipantInfo.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "(object)"
        msg = err["msg"].removeprefix("Value error, ")
        raise UserError(f"{path}: field {where!r}: {msg} [participant-json]") from None


def _read_rows(path: Path, columns: tuple[str, ...]) -> list[dict[str, str]]:
    """Rows of a CSV file with exactly ``columns`` (any order) as dicts of raw strings."""
    if not path.is_file():
        raise UserError(f"{path}: missing file")
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise UserError(f"{path}: empty file, expected the header "
                                f"{','.join(columns)} [columns]")
            header = [h.strip() for h in header]
            if sorted(header) != sorted(columns):
                raise UserError(f"{path}: header {','.join(header)} does not match the expected "
                                f"columns {','.join(columns)} [columns]")
            rows = []
            for i, rec in enumerate(reader, start=1):
                if not rec or all(not c.strip() for c in rec):
                    continue
                if len(rec) != len(header):
                    raise UserError(f"{path} row {i} (line {reader.line_num}): {len(rec)} fields, "
                                    f"expected {len(header)} [columns]")
                row = {k: v.strip() for k, v in zip(header, rec, strict=True)}
                row["_row"] = str(i)
                rows.append(row)
    except UnicodeDecodeError:
        raise UserError(f"{path}: not UTF-8 text") from None
    except csv.Error as exc:
        raise UserError(f"{path}: malformed CSV ({exc})") from None
    return rows


def _plain_int(raw: str) -> int | None:
    """``raw`` as an integer if it is a plain ASCII decimal integer, else None."""
    return int(raw) if INTEGER_RE.fullmatch(raw) else None


def _int_in(path: Path, row: dict[str, str], col: str, allowed: tuple[int, ...],
            rule: str, what: str) -> int:
    raw = row[col]
    value = _plain_int(raw)
    if value is None or value not in allowed:
        raise UserError(f"{path} row {row['_row']}: {col} must be {what}, got {raw[:40]!r} "
                        f"[{rule}]")
    return value


def _word_in(path: Path, row: dict[str, str], col: str, allowed: tuple[str, ...],
             rule: str) -> str:
    raw = row[col]
    if raw not in allowed:
        raise UserError(f"{path} row {row['_row']}: {col} must be one of "
                        f"{'|'.join(allowed)}, got {raw!r} [{rule}]")
    return raw


_NON_FINITE: Final[re.Pattern[str]] = re.compile(r"[-+]?(?:inf|infinity|nan)", re.IGNORECASE)


def _duration(path: Path, row: dict[str, str], outcome: str) -> float:
    raw = row["duration_s"]
    if raw == "":
        if outcome == "success":
            raise UserError(f"{path} row {row['_row']}: a success needs its duration_s "
                            "(seconds) [duration-required]")
        return math.nan  # the paper does not time failed attempts
    # inf and nan are numbers to float(), refused below as not finite
    if NUMBER_RE.fullmatch(raw) is None and _NON_FINITE.fullmatch(raw) is None:
        raise UserError(f"{path} row {row['_row']}: duration_s must be a number of seconds "
                        f"written with the digits 0-9 (e.g. 12.5), got {raw[:40]!r} "
                        "[duration-number]")
    value = float(raw)
    if not math.isfinite(value) or value <= 0:
        raise UserError(f"{path} row {row['_row']}: duration_s must be a finite number > 0, "
                        f"got {raw!r} [duration-positive]")
    return value


def read_trials(path: Path) -> pd.DataFrame:
    """``trials.csv`` -> DataFrame (task, mapping, attempt, outcome, duration_s), sorted.

    duration_s is in seconds; NaN only for a failed attempt whose time was not recorded.
    """
    rows = _read_rows(path, TRIAL_COLUMNS)
    if not rows:
        raise UserError(f"{path}: no trials (expected at least one row) [empty]")
    recs = []
    for row in rows:
        task = _int_in(path, row, "task", TASKS, "task", "a task number 1-5")
        mapping = _word_in(path, row, "mapping", MAPPINGS, "mapping")
        attempt = _plain_int(row["attempt"]) or 0
        if attempt < 1:
            raise UserError(f"{path} row {row['_row']}: attempt must be an integer 1-"
                            f"{MAX_ATTEMPTS}, got {row['attempt'][:40]!r} [attempt]")
        outcome = _word_in(path, row, "outcome", OUTCOMES, "outcome")
        recs.append({"task": task, "mapping": mapping, "attempt": attempt, "outcome": outcome,
                     "duration_s": _duration(path, row, outcome), "rowno": int(row["_row"])})
    df = pd.DataFrame(recs)
    _check_attempts(path, df)
    df = df.sort_values(["mapping", "task", "attempt"], kind="stable").drop(columns="rowno")
    return df.reset_index(drop=True)


def _check_attempts(path: Path, df: pd.DataFrame) -> None:
    """Rules across the rows of one task and mapping (see docs/study.md)."""
    for (task, mapping), g in df.groupby(["task", "mapping"], sort=True):
        g = g.sort_values(["attempt", "rowno"], kind="stable")
        where = f"task {task} {mapping}"
        seen: dict[int, int] = {}
        for rec in g.itertuples():
            if rec.attempt in seen:
                raise UserError(f"{path} row {rec.rowno}: {where} attempt {rec.attempt} already "
                                f"given in row {seen[rec.attempt]} [attempt-unique]")
            seen[rec.attempt] = rec.rowno
        attempts = list(g["attempt"])
        outcomes = list(g["outcome"])
        for k, (attempt, outcome, row) in enumerate(zip(attempts, outcomes, g["rowno"],
                                                        strict=True)):
            if attempt != k + 1:
                raise UserError(f"{path} row {row}: {where} attempt {attempt} follows attempt "
                                f"{k}; attempts are numbered 1, 2, 3 without gaps "
                                "[attempt-sequence]")
            if k > 0 and outcomes[k - 1] == "success":
                raise UserError(f"{path} row {row}: {where} attempt {attempt} comes after the "
                                f"success of attempt {k}; a success ends the task "
                                "[after-success]")
            if attempt > MAX_ATTEMPTS:
                if outcome == "success" and outcomes[:MAX_ATTEMPTS] == ["fail"] * MAX_ATTEMPTS:
                    raise UserError(f"{path} row {row}: {where} success after a third failure; "
                                    f"a task ends after {MAX_ATTEMPTS} failed attempts "
                                    "[after-third-failure]")
                raise UserError(f"{path} row {row}: {where} attempt {attempt}: at most "
                                f"{MAX_ATTEMPTS} attempts per task and mapping [max-attempts]")
        if outcomes[-1] == "fail" and len(outcomes) < MAX_ATTEMPTS:
            row = int(g["rowno"].iloc[-1])
            raise UserError(f"{path} row {row}: {where} attempt {attempts[-1]} failed but no "
                            f"attempt {attempts[-1] + 1} follows; a task ends with a success or "
                            f"the failure of attempt {MAX_ATTEMPTS} [incomplete]")


def read_likert(path: Path) -> pd.DataFrame:
    """``likert.csv`` -> DataFrame (mapping, question, answer), answers integers 1-5."""
    rows = _read_rows(path, LIKERT_COLUMNS)
    lo, hi = LIKERT_RANGE
    recs = []
    seen: dict[tuple[str, str], str] = {}
    for row in rows:
        mapping = _word_in(path, row, "mapping", MAPPINGS, "mapping")
        question = _word_in(path, row, "question", QUESTIONS, "question")
        answer = _int_in(path, row, "answer", tuple(range(lo, hi + 1)), "likert-range",
                         f"an integer {lo}-{hi}")
        if (mapping, question) in seen:
            raise UserError(f"{path} row {row['_row']}: {question} for {mapping} already "
                            f"answered in row {seen[mapping, question]} [likert-unique]")
        seen[mapping, question] = row["_row"]
        recs.append({"mapping": mapping, "question": question, "answer": answer})
    return pd.DataFrame(recs, columns=list(LIKERT_COLUMNS)).astype({"answer": "int64"})
