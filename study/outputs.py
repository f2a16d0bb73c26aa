"""What a command may write: output folders it owns, output files it may replace.

Every command checks its outputs here before it writes anything: :func:`claim_dir` for a
folder (new, empty or marked by this project, :data:`MARKER`), :func:`claim_file` for a file
(absent, or ``--force``); both refuse an output that is also an input and the protected roots
(:func:`protected_roots`). :func:`mark_claimed` marks a claimed folder when a command ends.

Method: docs/make.md, *Outputs*.
"""

from __future__ import annotations

import fnmatch
import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Final

from study.errors import UserError

#: The marker file of an output folder: JSON ``{"format": ..., "written_by": [command, ...]}``.
MARKER: Final[str] = ".pipeline-output"
MARKER_FORMAT: Final[str] = "tps-lrcn-teleop output folder"
#: Folders, relative to the repository root, that hold data no command may replace.
DATA_ROOTS: Final[tuple[str, ...]] = ("dataset/recordings", "dataset/participants")
REPO_ROOT: Final[Path] = Path(__file__).resolve().parents[1]

# folder (real path) -> commands that claimed it in this process
_claimed: dict[Path, set[str]] = {}
# real paths of this process's inputs, which no atomic write may replace
_inputs: set[Path] = set()
# (folder, commands) whose marker this process has written (by mark_if_claimed)
_marked: set[tuple[Path, frozenset[str]]] = set()


def _real(path: str | os.PathLike[str]) -> Path:
    return Path(os.path.realpath(os.fspath(path)))


def _bases() -> set[Path]:
    """The repository root and the working folder, where either looks like a checkout."""
    return {b for b in {REPO_ROOT, _real(Path.cwd())}
            if (b / "pyproject.toml").is_file() or any((b / r).is_dir() for r in DATA_ROOTS)}


def data_roots() -> set[Path]:
    """Real paths of the folders that hold recordings and participant data."""
    return {_real(b / r) for b in _bases() for r in DATA_ROOTS}


def protected_roots() -> set[Path]:
    """Real paths that are never an output: the data roots, the checkout, home and ``/``."""
    return data_roots() | _bases() | {_real("/"), _real(Path.home())}


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def _check_not_data_root(path: Path, flag: str) -> None:
    for root in sorted(protected_roots()):
        if _inside(root, path):
            what = "is" if root == path else "holds"
            kind = "a data root" if root in data_roots() else "a project or system folder"
            raise UserError(f"{flag} {path}: {what} {kind} ({root}), which is never a "
                            "command's output; choose a new folder, e.g. under dataset/derived/")


def _check_not_input(path: Path, inputs: Iterable[str | os.PathLike[str]], flag: str,
                     folder: bool) -> None:
    for given in inputs:
        src = _real(given)
        _inputs.add(src)
        if src == path or (folder and path in src.parents):
            raise UserError(f"{flag} {path}: is {'' if src == path else 'a folder holding '}"
                            f"the input {given}; write the output somewhere else")


def read_marker(folder: str | os.PathLike[str]) -> set[str] | None:
    """Commands recorded in ``folder``'s marker, or None when it has no readable marker."""
    path = Path(folder) / MARKER
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != MARKER_FORMAT:
        return None
    by = doc.get("written_by")
    return {str(c) for c in by} if isinstance(by, list) else None


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (the owner of a temporary file, say)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def write_marker(folder: str | os.PathLike[str], commands: Iterable[str]) -> None:
    """Record ``commands`` (with those already recorded) in ``folder``'s marker.

    Written by hand rather than with :func:`study.atomic.atomic_path`, which calls this
    module before each write."""
    folder = Path(folder)
    names = sorted((read_marker(folder) or set()) | set(commands))
    for stale in folder.glob(f"{MARKER}.tmp-*"):  # of a killed writer
        pid = stale.name.rsplit("-", 1)[-1]
        if pid.isdigit() and not pid_alive(int(pid)):
            stale.unlink(missing_ok=True)
    tmp = folder / f"{MARKER}.tmp-{os.getpid()}"
    tmp.write_text(json.dumps({"format": MARKER_FORMAT, "written_by": names}) + "\n")
    os.replace(tmp, folder / MARKER)


def _entries(folder: Path) -> list[str]:
    return sorted(e.name for e in folder.iterdir() if e.name != MARKER
                  and not (e.name.startswith(f"{MARKER}.tmp-")))


def listing(names: list[str]) -> str:
    """The first three of ``names``, and how many more (for a one-line message)."""
    more = f" and {len(names) - 3} more" if len(names) > 3 else ""
    return ", ".join(names[:3]) + more


def claim_dir(path: str | os.PathLike[str], command: str, *, force: bool = False,
              inputs: Iterable[str | os.PathLike[str]] = (), replaces: bool = False,
              own: Iterable[str] = (), flag: str = "--out") -> Path:
    """Check that ``command`` may write into the folder ``path``; returns ``path``.

    replaces: the command swaps the whole folder (so no other command's output may be in it,
    nor an input). A command that only adds files may read inputs from the folder: the
    atomic writes refuse to replace any of them (:func:`check_not_input`).
    own: glob patterns of the files the command writes; with ``force``, an unmarked folder
    whose entries all match them is taken over. Nothing is written here.
    """
    given = Path(path)
    real = _real(given)
    _check_not_data_root(real, flag)
    _check_not_input(real, inputs, flag, folder=replaces)
    if real.exists() and not real.is_dir():
        raise UserError(f"{flag} {given}: is a file, expected a folder")
    entries = _entries(real) if real.is_dir() else []
    writers = read_marker(real) if real.is_dir() else None
    own = tuple(own)
    if entries and writers is None:
        foreign = [e for e in entries if not any(fnmatch.fnmatch(e, p) for p in own)]
        if not (force and own and not foreign):
            hint = (f"; --force takes it over if it holds only this command's files "
                    f"({', '.join(own)})" if own else "")
            raise UserError(f"{flag} {given}: folder holds files this project did not write "
                            f"({listing(foreign or entries)}); give a new or empty folder"
                            f"{hint}")
    elif entries and replaces and writers - {command}:
        raise UserError(f"{flag} {given}: also holds the output of "
                        f"{', '.join(sorted(writers - {command}))}, which this command would "
                        "replace; give a folder of its own")
    _claimed.setdefault(real, set()).add(command)
    return given


def claim_file(path: str | os.PathLike[str], command: str, *, force: bool = False,
               inputs: Iterable[str | os.PathLike[str]] = (), flag: str = "--out",
               data_root_ok: bool = False) -> Path:
    """Check that ``command`` may write the file ``path``; returns ``path``.

    A file that exists is replaced only with ``force``; an input or a folder is never
    replaced, nor a file inside a data root unless ``data_root_ok`` (``import``, whose
    documented output folder is ``dataset/recordings``; such a folder is never marked). When
    the file's folder is new, empty or marked, the folder is claimed too, so that the marker
    records this command beside the others writing there.
    """
    given = Path(path)
    real = _real(given)
    _check_not_input(real, inputs, flag, folder=False)
    if real.is_dir():
        raise UserError(f"{flag} {given}: is a folder, expected a file name")
    if real.exists():
        inside = [r for r in data_roots() if r in real.parents]
        if inside and not data_root_ok:
            raise UserError(f"{flag} {given}: lies in {inside[0]}, whose files no command "
                            "replaces; choose another file name")
        if not force:
            raise UserError(f"{flag} {given}: exists; pass --force to replace it, or choose "
                            "another file name")
    parent = real.parent
    if data_root_ok:  # a recording: its folder is the user's, not an output folder
        return given
    if not parent.exists() or not _entries(parent) or read_marker(parent) is not None:
        _claimed.setdefault(parent, set()).add(command)
    return given


def check_not_input(target: str | os.PathLike[str]) -> None:
    """Refuse to replace ``target`` when it is one of this process's claimed inputs."""
    if _inputs and _real(target) in _inputs:
        raise UserError(f"{target}: is an input of this command and is not replaced; write "
                        "the output somewhere else")


def claimed_commands(folder: str | os.PathLike[str]) -> set[str]:
    """Commands of this process that claimed ``folder`` (empty when none did)."""
    return _claimed.get(_real(folder), set())


def mark_if_claimed(folder: Path) -> None:
    """Write the marker of ``folder`` if this process claimed it, once per set of commands
    (called by the atomic writes before they rename into the folder)."""
    commands = claimed_commands(folder)
    key = (_real(folder), frozenset(commands))
    if commands and key not in _marked and folder.is_dir():
        write_marker(folder, commands)
        _marked.add(key)


def mark_claimed() -> None:
    """Write the marker of every claimed folder that exists now (at a command's end)."""
    for folder, commands in _claimed.items():
        if folder.is_dir():
            write_marker(folder, commands)
