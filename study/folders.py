"""Participant folders: read one or a root of them, validated; write one atomically.

The simulation writes its participants with :func:`write_participant`; the analysis reads
every participant with :func:`load_root`. A folder's calibration recording (an MCAP
episode) is opened only by a ``recording_check`` the caller passes (the analysis uses the
pipeline's episode reader), so this module needs no MCAP stack.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from study import schema
from study.atomic import atomic_dir
from study.errors import UserError
from study.ids import check_participant_id, natural_key
from study.schema import ParticipantInfo

#: (recording path, participant id) -> None; raises UserError when the recording is unusable
RecordingCheck = Callable[[Path, str], None]


@dataclass(frozen=True)
class Participant:
    """One validated participant folder.

    trials: task, mapping, attempt, outcome, duration_s (s; NaN for an untimed failure).
    likert: mapping, question, answer (empty when the folder has no likert.csv).
    """

    info: ParticipantInfo
    trials: pd.DataFrame
    likert: pd.DataFrame
    folder: Path

    @property
    def id(self) -> str:
        return self.info.id

    @property
    def has_likert(self) -> bool:
        return not self.likert.empty


def allowed_files(info: ParticipantInfo) -> set[str]:
    """The file names a participant folder may hold."""
    files = {schema.PARTICIPANT_FILE, schema.TRIALS_FILE, schema.LIKERT_FILE}
    if info.calibration:
        files.add(info.calibration)
    return files


def load_participant(folder: str | os.PathLike[str], expect_id: str | None = None,
                     recording_check: RecordingCheck | None = None) -> Participant:
    """Validate and load one participant folder; raise :class:`UserError` on any rule.

    expect_id: the id the folder must carry (default: the folder's name).
    recording_check: opens the calibration recording (else only its presence is checked).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"{folder}: no such participant folder")
    info = schema.read_participant_json(folder / schema.PARTICIPANT_FILE)
    expected = expect_id or folder.name
    if info.id != expected:
        what = "requested id" if expect_id else "folder name"
        raise UserError(f"{folder / schema.PARTICIPANT_FILE}: id {info.id!r} differs from the "
                        f"{what} {expected!r} [id-folder]")
    allowed = allowed_files(info)
    for entry in sorted(folder.iterdir()):
        if entry.name.startswith("."):
            continue  # editor and OS files; never copied by add
        if entry.name not in allowed or not entry.is_file():
            raise UserError(f"{folder}: unexpected entry {entry.name!r}; a participant folder "
                            f"holds only {', '.join(sorted(allowed))} [files]")
    trials = schema.read_trials(folder / schema.TRIALS_FILE)
    likert_path = folder / schema.LIKERT_FILE
    likert = (schema.read_likert(likert_path) if likert_path.exists()
              else pd.DataFrame(columns=list(schema.LIKERT_COLUMNS)).astype({"answer": "int64"}))
    if info.calibration:
        path = folder / info.calibration
        if not path.is_file():
            raise UserError(f"{path}: participant.json names calibration {path.name!r} but the "
                            "file is missing [calibration]")
        if recording_check is not None:
            recording_check(path, info.id)
    return Participant(info, trials, likert, folder)


def load_root(root: str | os.PathLike[str], source: str | tuple[str, ...] | None = None,
              recording_check: RecordingCheck | None = None) -> list[Participant]:
    """Every participant folder under ``root`` (p1, p2, ..., p10 order).

    Hidden entries (leftovers of an interrupted add) and plain files (a provenance note)
    are skipped. A missing root is an empty cohort. ``source``: require this source (or one
    of these sources).
    """
    allowed = (source,) if isinstance(source, str) else source
    root = Path(root)
    if not root.is_dir():
        return []
    out = []
    seen: dict[str, str] = {}
    for entry in root.iterdir():
        if entry.name.startswith(".") or not entry.is_dir():
            continue
        try:
            check_participant_id(entry.name)
        except UserError as exc:
            raise UserError(f"{entry}: folder name is not a participant id ({exc})") from None
        if entry.name.lower() in seen:  # the same folder on a case-insensitive file system
            raise UserError(f"{entry}: participant ids {seen[entry.name.lower()]!r} and "
                            f"{entry.name!r} differ only in case [id-case]")
        seen[entry.name.lower()] = entry.name
        p = load_participant(entry, recording_check=recording_check)
        if allowed is not None and p.info.source not in allowed:
            raise UserError(f"{entry / schema.PARTICIPANT_FILE}: source {p.info.source!r} under "
                            f"{root}, which holds {' or '.join(map(repr, allowed))} "
                            "participants only [source-root]")
        out.append(p)
    return sorted(out, key=lambda p: natural_key(p.id))


def trials_frame(participants: list[Participant]) -> pd.DataFrame:
    """Tidy trials of many participants: participant, source, task, mapping, attempt, ..."""
    cols = ["participant", "source", *schema.TRIAL_COLUMNS]
    frames = [p.trials.assign(participant=p.id, source=p.info.source) for p in participants]
    if not frames:
        return pd.DataFrame(columns=cols)
    return pd.concat(frames, ignore_index=True)[cols]


def likert_frame(participants: list[Participant]) -> pd.DataFrame:
    """Tidy Likert answers of many participants: participant, source, mapping, question, answer."""
    cols = ["participant", "source", *schema.LIKERT_COLUMNS]
    frames = [p.likert.assign(participant=p.id, source=p.info.source)
              for p in participants if p.has_likert]
    if not frames:
        return pd.DataFrame(columns=cols)
    return pd.concat(frames, ignore_index=True)[cols]


def write_participant(root: str | os.PathLike[str], info: dict[str, Any],
                      trials: pd.DataFrame, likert: pd.DataFrame | None = None,
                      replace: bool = False) -> Path:
    """Write a participant folder ``root/<id>`` from tables, validated, atomically.

    For generators of participants (the simulation stage): info is the participant.json
    object; trials has the columns of trials.csv (duration_s NaN for an untimed failure);
    likert the columns of likert.csv. The folder is validated before it is renamed in.
    """
    root = Path(root)
    pid = check_participant_id(info.get("id"))
    target = root / pid
    if target.exists() and not replace:
        raise UserError(f"{target}: participant {pid!r} already exists (use replace=True)")
    with atomic_dir(target) as tmp:
        (tmp / schema.PARTICIPANT_FILE).write_text(json.dumps(info, indent=2) + "\n",
                                                   encoding="utf-8")
        trials.loc[:, list(schema.TRIAL_COLUMNS)].to_csv(tmp / schema.TRIALS_FILE, index=False,
                                                         lineterminator="\n")
        if likert is not None and not likert.empty:
            likert.loc[:, list(schema.LIKERT_COLUMNS)].to_csv(
                tmp / schema.LIKERT_FILE, index=False, lineterminator="\n")
        load_participant(tmp, expect_id=pid)
    return target
