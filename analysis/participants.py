"""Participant folders: load and validate them, add one to a dataset atomically.

``python -m analysis participant add --id ID --from DIR [--replace]`` copies a validated
folder into ``dataset/participants/<ID>``; ``participant validate DIR...`` only checks.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import pandas as pd

from analysis import schema
from analysis.schema import ParticipantInfo, check_participant_id
from pipeline.atomic import atomic_dir
from pipeline.errors import UserError

REAL_ROOT: Final[Path] = Path("dataset/participants")
SIMULATED_ROOT: Final[Path] = Path("dataset/derived/simulated/participants")
#: The source every participant under a default root must have: the two are never mixed.
ROOT_SOURCE: Final[dict[Path, str]] = {REAL_ROOT: "real", SIMULATED_ROOT: "simulated"}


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


def _allowed_files(info: ParticipantInfo) -> set[str]:
    files = {schema.PARTICIPANT_FILE, schema.TRIALS_FILE, schema.LIKERT_FILE}
    if info.calibration:
        files.add(info.calibration)
    return files


def load_participant(folder: str | os.PathLike[str], check_recording: bool = True,
                     expect_id: str | None = None) -> Participant:
    """Validate and load one participant folder; raise :class:`UserError` on any rule.

    expect_id: the id the folder must carry (default: the folder's name).
    check_recording: also open the calibration recording (else only check it exists).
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
    allowed = _allowed_files(info)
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
        _check_recording(folder / info.calibration, info.id, check_recording)
    return Participant(info, trials, likert, folder)


def _check_recording(path: Path, pid: str, full: bool) -> None:
    if not path.is_file():
        raise UserError(f"{path}: participant.json names calibration {path.name!r} but the "
                        "file is missing [calibration]")
    if not full:
        return
    from pipeline.episode import open_episode  # mcap readers, only when a recording exists

    meta = open_episode(path, kind="calibration").meta
    if meta.participant != pid:
        raise UserError(f"{path}: recording belongs to participant {meta.participant!r}, not "
                        f"{pid!r} [calibration]")


def natural_key(pid: str) -> tuple[str, int]:
    """Sort key of an id: p2 before p10."""
    letters = pid.rstrip("0123456789")
    return letters, int(pid[len(letters):] or 0)


def load_root(root: str | os.PathLike[str], source: str | None = None,
              check_recording: bool = False) -> list[Participant]:
    """Every participant folder under ``root`` (p1, p2, ..., p10 order).

    Hidden entries (leftovers of an interrupted add) and plain files (a provenance note)
    are skipped. A missing root is an empty cohort. ``source``: require this source.
    """
    root = Path(root)
    if not root.is_dir():
        return []
    out = []
    for entry in root.iterdir():
        if entry.name.startswith(".") or not entry.is_dir():
            continue
        try:
            check_participant_id(entry.name)
        except UserError as exc:
            raise UserError(f"{entry}: folder name is not a participant id ({exc})") from None
        p = load_participant(entry, check_recording=check_recording)
        if source is not None and p.info.source != source:
            raise UserError(f"{entry / schema.PARTICIPANT_FILE}: source {p.info.source!r} under "
                            f"{root}, which holds {source!r} participants only [source-root]")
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


def _expected_source(root: Path) -> str | None:
    for default, source in ROOT_SOURCE.items():
        if root.resolve() == default.resolve():
            return source
    return None


def add_participant(src: str | os.PathLike[str], root: str | os.PathLike[str] = REAL_ROOT,
                    pid: str | None = None, replace: bool = False) -> Path:
    """Validate ``src`` and copy it to ``root/<id>`` atomically; return the new folder.

    The copy is built in a hidden temporary folder beside the target, validated again there
    and renamed into place, so a failure at any point leaves ``root`` as it was.
    """
    src, root = Path(src), Path(root)
    if pid is not None:
        check_participant_id(pid)
    if not src.is_dir():
        raise UserError(f"{src}: no such folder (expected a participant folder with "
                        f"{schema.PARTICIPANT_FILE} and {schema.TRIALS_FILE})")
    pid = pid or schema.read_participant_json(src / schema.PARTICIPANT_FILE).id
    info = load_participant(src, check_recording=True, expect_id=pid).info
    target = root / pid
    if target.exists() and not replace:
        raise UserError(f"{target}: participant {pid!r} already exists (use --replace to "
                        "overwrite it)")
    expected = _expected_source(root)
    if expected is not None and info.source != expected:
        raise UserError(f"{src / schema.PARTICIPANT_FILE}: source {info.source!r} cannot be "
                        f"added to {root}, which holds {expected!r} participants only "
                        "[source-root]")
    files = [name for name in sorted(_allowed_files(info)) if (src / name).is_file()]
    with atomic_dir(target) as tmp:
        for name in files:
            # copyfile, not copy2: fresh mtimes, so Make sees the added data as new.
            shutil.copyfile(src / name, tmp / name)
        load_participant(tmp, check_recording=False, expect_id=pid)  # the copy, as written
    return target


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
        load_participant(tmp, check_recording=True, expect_id=pid)
    return target


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    add = sub.add_parser("add", help="validate a participant folder and add it atomically")
    add.add_argument("--from", dest="src", required=True, type=Path,
                     help="folder with participant.json, trials.csv [, likert.csv, *.mcap]")
    add.add_argument("--id", dest="pid", default=None,
                     help=f"participant id ({schema.ID_FORM}); default: the id in the folder")
    add.add_argument("--root", type=Path, default=REAL_ROOT,
                     help=f"dataset folder of participants (default {REAL_ROOT})")
    add.add_argument("--replace", action="store_true",
                     help="replace an existing participant of the same id")
    val = sub.add_parser("validate", help="check participant folders or roots, write nothing")
    val.add_argument("paths", nargs="+", type=Path,
                     help="participant folders, or roots holding participant folders")


def run(args: argparse.Namespace) -> int:
    if args.action == "add":
        target = add_participant(args.src, args.root, args.pid, args.replace)
        print(f"added {target}")
        return 0
    for path in args.paths:
        if (path / schema.PARTICIPANT_FILE).exists():
            # A folder to be added may be named anything; its id is the one inside.
            pid = schema.read_participant_json(path / schema.PARTICIPANT_FILE).id
            p = load_participant(path, check_recording=True, expect_id=pid)
            print(f"ok {path}: {p.id} ({p.info.source}, {len(p.trials)} trials, "
                  f"{len(p.likert)} Likert answers)")
        else:
            if not path.is_dir():
                raise UserError(f"{path}: not a participant folder nor a root of participant "
                                f"folders (expected a folder with {schema.PARTICIPANT_FILE})")
            ps = load_root(path, check_recording=True)
            if not ps:
                raise UserError(f"{path}: holds no participant folders (expected "
                                f"{path}/<id>/{schema.PARTICIPANT_FILE}); nothing checked")
            print(f"ok {path}: {len(ps)} participants ({', '.join(p.id for p in ps)})")
    return 0
