"""``--help`` of the two entry points lists every command without importing any of them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

PROBE = """
import contextlib, io, sys
import {entry} as entry
with contextlib.redirect_stdout(io.StringIO()) as out, contextlib.suppress(SystemExit):
    from pipeline.cli import run_commands
    run_commands("prog", "", entry.COMMANDS, ["--help"])
loaded = sorted(m for m in entry.COMMANDS.values() if m in sys.modules)
heavy = sorted(m for m in ("torch", "rerun", "mujoco", "dask") if m in sys.modules)
missing = [name for name in entry.COMMANDS if name not in out.getvalue()]
print(loaded, heavy, missing)
"""


@pytest.mark.parametrize("entry", ["pipeline.__main__", "analysis.__main__"])
def test_help_imports_no_command_module(entry):
    r = subprocess.run([sys.executable, "-c", PROBE.format(entry=entry)], cwd=REPO,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[] [] []"


def test_help_lines_are_the_modules_docstrings():
    import importlib

    from pipeline.__main__ import COMMANDS
    from pipeline.cli import summary_line

    for module in COMMANDS.values():
        doc = (importlib.import_module(module).__doc__ or "").strip().splitlines()
        assert summary_line(module) == (doc[0] if doc else None)


def test_makes_stage_list_names_commands_of_the_table():
    """Make's STAGES (the roots of each stage's generated prerequisites) are command modules
    of the two tables (or views of ``viz``), so a renamed command cannot leave Make behind."""
    import re

    from analysis.__main__ import COMMANDS as ANALYSIS
    from pipeline.__main__ import COMMANDS as PIPELINE
    from pipeline.viz.cli import VIEWS

    text = (REPO / "Makefile").read_text()
    stages = text.split("STAGES :=", 1)[1].split("\nPROJECT_PY", 1)[0]
    roots = re.findall(r"=(?:\$\(ENTRY\)|analysis\.__main__),([\w.]+)", stages)
    known = set(PIPELINE.values()) | set(ANALYSIS.values()) | set(VIEWS.values())
    assert roots and not sorted(set(roots) - known)
