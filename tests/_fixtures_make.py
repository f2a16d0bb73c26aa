"""A temporary copy of the build (Makefile, mk/, tools/, sources) to run GNU Make in."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TREE = ("Makefile", "mk", "tools", "pipeline", "analysis", "bench", "notebooks",
        "pyproject.toml", "constraints.txt", "dataset/participants")
LAYOUT = ("dataset/derived/episodes", "dataset/derived/hands", "dataset/derived/models",
          "dataset/derived/calibration", "dataset/derived/maps", "dataset/derived/simulated/pool",
          *(f"reports/{d}" for d in ("rrd", "notebooks", "tables", "mapping", "figures",
                                     "teleop", "simulation", "stats")))
# never reinstall the shared environment: the install stamp is taken as up to date
NO_INSTALL = ("-o", ".venv/.installed-stamp")


def make(root: Path, *args: str, check: bool = False,
         timeout: float = 120) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    r = subprocess.run(["make", "--no-print-directory", *NO_INSTALL, *args], cwd=root, env=env,
                       capture_output=True, text=True, timeout=timeout)
    if check:
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return r


def copy_tree(dest: Path, venv: bool = False) -> Path:
    """The build and its sources under ``dest``; ``venv``: link the project's environment."""
    for rel in TREE:
        src = REPO / rel
        if src.is_dir():
            shutil.copytree(src, dest / rel, ignore=shutil.ignore_patterns("__pycache__",
                                                                             "*.pyc"))
        else:
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    if venv:
        (dest / ".venv").symlink_to((REPO / ".venv").resolve())
    else:
        (dest / ".venv").mkdir()
        (dest / ".venv" / ".installed-stamp").touch()
    return dest
