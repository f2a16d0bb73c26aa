"""Participant folders: load and validate them, add one to a dataset atomically.

``python -m analysis participant add --id ID --from DIR [--replace]`` copies a validated
folder into ``dataset/participants/<ID>``; ``participant validate DIR...`` only checks.
The folder contract itself (files, rules, reading and writing) is :mod:`study.schema` and
:mod:`study.folders`; this module adds the study's roots and opens calibration recordings
with the pipeline's episode reader.
"""

from __future__ import annotations

import argparse
import os
import shutil
from pathlib import Path
from typing import Final

from study import folders, schema
from study.atomic import atomic_dir
from study.errors import UserError
from study.folders import (
    Participant,
    likert_frame,
    trials_frame,
    write_participant,
)
from study.ids import check_participant_id, natural_key

__all__ = ["REAL_ROOT", "ROOT_SOURCE", "SIMULATED_ROOT", "Participant", "add_participant",
           "likert_frame", "load_participant", "load_root", "natural_key", "trials_frame",
           "write_participant"]

REAL_ROOT: Final[Path] = Path("dataset/participants")
SIMULATED_ROOT: Final[Path] = Path("dataset/derived/simulated/participants")
#: The sources a participant under a default root may have: simulated participants are never
#: mixed with recorded ones; the participants root also takes the invented "example" folder
#: (analysed as its own cohort, never with the real one).
ROOT_SOURCE: Final[dict[Path, tuple[str, ...]]] = {REAL_ROOT: ("real", "example"),
                                                   SIMULATED_ROOT: ("simulated",)}


def _check_recording(path: Path, pid: str) -> None:
    """Open a participant's calibration recording and check whose it is."""
    from pipeline.episode import open_episode  # mcap readers, only when a recording exists

    meta = open_episode(path, kind="calibration").meta
    if meta.participant != pid:
        raise UserError(f"{path}: recording belongs to participant {meta.participant!r}, not "
                        f"{pid!r} [calibration]")


def load_participant(folder: str | os.PathLike[str], check_recording: bool = True,
                     expect_id: str | None = None) -> Participant:
    """Validate and load one participant folder (:func:`study.folders.load_participant`).

    check_recording: also open the calibration recording (else only check it exists).
    """
    return folders.load_participant(folder, expect_id,
                                    _check_recording if check_recording else None)


def load_root(root: str | os.PathLike[str], source: str | None = None,
              check_recording: bool = False) -> list[Participant]:
    """Every participant folder under ``root`` (:func:`study.folders.load_root`)."""
    return folders.load_root(root, source, _check_recording if check_recording else None)


def _expected_source(root: Path) -> tuple[str, ...] | None:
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
    if expected is not None and info.source not in expected:
        raise UserError(f"{src / schema.PARTICIPANT_FILE}: source {info.source!r} cannot be "
                        f"added to {root}, which holds {' or '.join(map(repr, expected))} "
                        "participants only [source-root]")
    files = [name for name in sorted(folders.allowed_files(info)) if (src / name).is_file()]
    with atomic_dir(target) as tmp:
        for name in files:
            # copyfile, not copy2: fresh mtimes, so Make sees the added data as new.
            shutil.copyfile(src / name, tmp / name)
        load_participant(tmp, check_recording=False, expect_id=pid)  # the copy, as written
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
