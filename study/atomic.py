"""Atomic writes: a temporary file in the target's folder, then ``os.replace``.

An interrupted stage therefore never leaves a half-written artifact that a later stage
would trust: either the old file (or nothing) is there, or the complete new one. Temporary
names are hidden and carry the writer's process id (``.NAME.tmp-PID-XXXX``); they are removed
on every exit path that Python sees, and those of a killed writer (whose process is gone) are
removed by the next write of the same target.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from study import outputs

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``target``; rename it onto ``target`` on success.

    On an exception the temporary file is removed and ``target`` is left untouched.
    """
    target = Path(target)
    outputs.check_not_input(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(target)
    fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(target), suffix=suffix or ".tmp",
                               dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        if tmp_path.exists():  # mkstemp creates 0600; give the artifact the usual mode
            os.chmod(tmp_path, 0o666 & ~_UMASK)
        outputs.mark_if_claimed(target.parent)
        os.replace(tmp_path, target)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_dir(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary folder beside ``target``; swap it in for ``target`` on success.

    The previous ``target`` (if any) is kept until the new one is complete, then removed.
    """
    target = Path(target)
    outputs.check_not_input(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(target)
    tmp = Path(tempfile.mkdtemp(prefix=_tmp_prefix(target), dir=target.parent))
    os.chmod(tmp, 0o777 & ~_UMASK)
    try:
        yield tmp
        writers = (outputs.read_marker(target) or set()) | outputs.claimed_commands(target)
        if writers:  # the folder keeps its marker across the swap
            outputs.write_marker(tmp, writers)
        outputs.mark_if_claimed(target.parent)
        if target.is_dir() and not target.is_symlink() and _exchange(tmp, target):
            shutil.rmtree(tmp, ignore_errors=True)  # tmp now holds the previous folder
            return
        old = None
        if target.exists():
            # a kill between these two renames leaves the previous folder at ``old``: the
            # next write of ``target`` puts it back (remove_stale_temporaries)
            old = target.with_name(f".{target.name}.old-{os.getpid()}")
            os.replace(target, old)
        os.replace(tmp, target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step with Linux's ``renameat2(RENAME_EXCHANGE)``.

    Python's ``os`` has no exchanging rename, and two ``os.replace`` calls leave a moment in
    which ``b`` does not exist; returns False where the call is unavailable (another OS, an
    old kernel, a file system without it), and the caller falls back to two renames.
    """
    libc = _libc()
    if libc is None:
        return False
    rc = libc.renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    return rc == 0


@functools.cache
def _libc() -> Any:
    if sys.platform != "linux":
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                                   ctypes.c_uint]
        return libc
    except (OSError, AttributeError):
        return None


def _tmp_prefix(target: Path) -> str:
    return f".{target.name}.tmp-{os.getpid()}-"


def remove_stale_temporaries(target: str | os.PathLike[str]) -> list[str]:
    """Remove the temporary files and folders of ``target`` left by writers that were killed
    (their process is gone), putting back a previous folder that a kill left aside; returns
    their names."""
    target = Path(target)
    removed: list[str] = []
    try:
        siblings = list(target.parent.iterdir())
    except OSError:
        return removed
    for tag in ("tmp", "old"):
        head = f".{target.name}.{tag}-"
        for entry in siblings:
            if not entry.name.startswith(head):
                continue
            pid = entry.name[len(head):].split("-", 1)[0]
            if not pid.isdigit() or outputs.pid_alive(int(pid)):
                continue
            if tag == "old" and not os.path.lexists(target):
                os.replace(entry, target)  # killed mid-swap: the previous folder comes back
                removed.append(entry.name)
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                entry.unlink(missing_ok=True)
            removed.append(entry.name)
    return removed


def write_json(target: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``target`` atomically."""
    with atomic_path(target, suffix=".json") as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=False, default=_to_builtin) + "\n")


def _to_builtin(obj: Any) -> Any:
    """JSON fallback for numpy scalars/arrays and paths."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
